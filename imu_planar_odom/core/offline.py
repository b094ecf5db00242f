"""
Offline tracking: the pipeline of :mod:`imu_planar_odom.core.tracker` over whole recordings.

- :func:`track_arrays` loops over :meth:`~imu_planar_odom.core.tracker.PlanarTracker.step`,
  the node's own per-sample pipeline, and collects its poses into a :class:`Trajectory`
  (stamps in ns; x, y in m in odom; heading in rad; speeds in m/s; the covariance), with the
  biases, counts and log lines in an :class:`OfflineResult`;
- :func:`integrate_with_bias` integrates from the first sample with biases the caller gives
  (no calibration, no zero-velocity updates: the paper's fig. 4);
- :func:`track_zero_drift` tracks with offsets fitted so that the velocity is zero at every
  stop (:mod:`~.zero_drift`), or falls back to the rest-window track with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from operator import attrgetter

from imu_planar_odom.core.algorithms import STATE_FIELDS
from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import (COVARIANCE_FIELDS, NoiseModel, OdometryCovariance,
                                             yaw_rate_variance)
from imu_planar_odom.core.tracker import Counters, PlanarTracker, Status
from imu_planar_odom.core.zero_drift import (describe_fallback, fit_zero_drift, integrate_fit,
                                             ZeroDriftFit)
import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """
    One row per published pose (the start pose of each calibration, then every integrated one).

    :param stamp_ns: (N,) int64 stamps, ns.
    :param x: (N,) m in odom; ``y`` likewise.
    :param yaw: (N,) heading, rad, unwrapped.
    :param v: (N,) speed along base_link +x, m/s.
    :param yaw_rate: (N,) rad/s about +z.
    :param d: (N,) path length, m.
    :param var_xy: (N,) variance of x and of y, m²; ``var_yaw`` rad²; ``var_v`` (m/s)²;
        ``var_yaw_rate`` (rad/s)² (one value per calibration).
    :param segment: (N,) index of the calibration the row belongs to (0, 1, ... after resets).
    :param stationary: (N,) bool: the pose is held by a zero-velocity update (``zupt``).
    :param v_left: (N,) velocity along base_link +y, m/s (Algorithm 3; else 0).
    :param cov: the full pose and twist covariance, fields of shape (N,)
        (:mod:`imu_planar_odom.core.covariance`); the ``var_*`` columns are taken from it.
    """

    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    yaw_rate: np.ndarray
    d: np.ndarray
    var_xy: np.ndarray
    var_yaw: np.ndarray
    var_v: np.ndarray
    var_yaw_rate: np.ndarray
    segment: np.ndarray
    stationary: np.ndarray | None = None
    v_left: np.ndarray | None = None
    cov: OdometryCovariance | None = None

    def __post_init__(self) -> None:
        """Fill the optional columns with their neutral values."""
        n = self.stamp_ns.shape[0]
        if self.stationary is None:
            object.__setattr__(self, 'stationary', np.zeros(n, dtype=bool))
        if self.v_left is None:
            object.__setattr__(self, 'v_left', np.zeros(n))

    def __len__(self) -> int:
        """Return the number of rows."""
        return int(self.stamp_ns.shape[0])


@dataclass(frozen=True)
class OfflineResult:
    """
    Everything :func:`track_arrays` found.

    :param trajectory: the poses.
    :param biases: one :class:`RestBias` per segment that calibrated.
    :param counters: counts with the same meaning as the node's.
    :param messages: refusals and resets, for the log.
    :param stops: one line per stop begun and ended (``zupt``), for the log.
    :param final_bias: the biases at the end (refined at the stops with ``zupt``), or
        ``None`` if nothing calibrated.
    """

    trajectory: Trajectory
    biases: list[RestBias]
    counters: Counters
    messages: list[str] = field(default_factory=list)
    stops: list[str] = field(default_factory=list)
    final_bias: RestBias | None = None


#: The columns of a :class:`Trajectory` row, in the order :func:`track_arrays` collects them.
_ROW = ('stamp_ns',) + STATE_FIELDS + ('var_xy', 'var_yaw', 'var_v', 'stationary', 'segment',
                                       'var_yaw_rate') + COVARIANCE_FIELDS


def track_arrays(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                 cfg: TrackerConfig, start_bias: RestBias | None = None) -> OfflineResult:
    """
    Calibrate and integrate a whole recording: :meth:`PlanarTracker.step` per sample.

    This is the node's pipeline, sample by sample, so the poses are the node's.

    :param stamp_ns: (N,) int64 stamps, ns, in arrival order.
    :param accel: (N, 3) specific force, m/s², phone frame.
    :param gyro: (N, 3) angular rate, rad/s, phone frame.
    :param cfg: the settings; identical to the node's for identical results.
    :param start_bias: skip the rest window and start from these biases (a bias file).
    """
    tracker = PlanarTracker(cfg, start_bias=start_bias)
    biases: list[RestBias] = []
    messages: list[str] = []
    stops: list[str] = []
    rows: list[tuple] = []
    state_values = attrgetter(*STATE_FIELDS)
    cov_values = attrgetter(*COVARIANCE_FIELDS)
    rate_var = 0.0
    step = tracker.step
    calibrated, gap = Status.CALIBRATED, Status.GAP
    stamps = np.asarray(stamp_ns, dtype=np.int64).tolist()
    samples = np.concatenate([np.asarray(accel, dtype=np.float64),
                              np.asarray(gyro, dtype=np.float64)], axis=1).tolist()
    for t, (ax, ay, az, wx, wy, wz) in zip(stamps, samples):
        u = step(t, ax, ay, az, wx, wy, wz)
        status = u.status
        if status is calibrated:
            biases.append(tracker.bias)
            rate_var = yaw_rate_variance(NoiseModel.from_bias(tracker.bias, cfg.algorithm,
                                                              cfg.min_speed))
        elif u.stop:
            stops.append(f'{t * 1e-9:.3f} s: {u.message}')
        elif u.message and status is not gap:
            messages.append(u.message)
        if u.state is not None:
            rows.append((t, *state_values(u.state), u.var_xy, u.var_yaw, u.var_v,
                         u.stationary, len(biases) - 1, rate_var, *cov_values(u.cov)))
    return OfflineResult(_trajectory(rows), biases, tracker.counters, messages, stops,
                         tracker.bias)


def _trajectory(rows: list[tuple]) -> Trajectory:
    """Return the :class:`Trajectory` of the collected rows (:data:`_ROW`)."""
    table = np.array(rows, dtype=np.float64).reshape(len(rows), len(_ROW)).T
    cols: dict[str, object] = dict(zip(_ROW, table))
    cols['stamp_ns'] = np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows))
    cols['stationary'] = table[_ROW.index('stationary')].astype(bool)
    cols['segment'] = table[_ROW.index('segment')].astype(np.int64)
    cols['cov'] = OdometryCovariance(*(cols.pop(f) for f in COVARIANCE_FIELDS))
    return Trajectory(**cols)


def integrate_with_bias(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                        cfg: TrackerConfig, bias: RestBias) -> Trajectory:
    """
    Integrate a recording with given biases from its first sample on (no calibration).

    This is the integration :func:`track_arrays` runs after its rest window, with the biases
    chosen by the caller: for example a calibration's own (``stamp_ns`` starting at its
    ``end_ns``), none, or twice it, as in the paper's fig. 4. ``zupt`` is off.

    :param stamp_ns: (N,) int64 strictly increasing stamps, ns; the pose starts at the origin
        at ``stamp_ns[0]``.
    :param accel: (N, 3) specific force, m/s², phone frame.
    :param gyro: (N, 3) angular rate, rad/s, phone frame.
    :param bias: a_fwd, a_left (m/s², base_link) and w_z (rad/s) to subtract, with the noise
        that sets the covariance.
    """
    return track_arrays(stamp_ns, accel, gyro, replace(cfg, zupt=False),
                        start_bias=bias).trajectory


@dataclass(frozen=True)
class ZeroDriftResult:
    """
    What :func:`track_zero_drift` found.

    :param result: the track (zero-drift, or the rest-window one when it fell back).
    :param fit: the fitted offsets, or ``None`` when it fell back.
    :param warning: why it fell back, or empty.
    """

    result: OfflineResult
    fit: ZeroDriftFit | None
    warning: str = ''


def track_zero_drift(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                     cfg: TrackerConfig) -> ZeroDriftResult:
    """
    Track a whole recording with offsets fitted so the velocity is zero at every stop.

    See :mod:`imu_planar_odom.core.zero_drift`. The rest window and the rules for bad samples
    are those of :func:`track_arrays` (which runs first, with ``zupt`` off); a recording that
    cannot be fitted (no stop after the motion, or a time jump back) falls back to that rest
    result with a warning. The covariance columns are the rest result's.
    """
    rest_cfg = replace(cfg, zupt=False)
    rest = track_arrays(stamp_ns, accel, gyro, rest_cfg)
    if rest.counters.time_jumps:
        return ZeroDriftResult(rest, None, 'zero-drift: the stamps jump back (several '
                               'recordings?): using the rest-window biases')
    if rest.counters.gaps:
        return ZeroDriftResult(rest, None, f'zero-drift: {rest.counters.gaps} gaps longer than '
                               f'max_dt {cfg.max_dt:g} s, across which the velocity is unknown: '
                               'using the rest-window biases')
    if not rest.biases:
        return ZeroDriftResult(rest, None, '')
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    accel = np.asarray(accel, dtype=np.float64)
    gyro = np.asarray(gyro, dtype=np.float64)
    finite = np.isfinite(accel).all(axis=1) & np.isfinite(gyro).all(axis=1) & (stamp_ns > 0)
    t, a, g = stamp_ns[finite], accel[finite], gyro[finite]
    keep = np.ones(t.shape[0], dtype=bool)
    keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    t, a, g = t[keep], a[keep], g[keep]
    bias = rest.biases[0]
    start = int(np.searchsorted(t, bias.end_ns))
    fit = fit_zero_drift(t, a, g, rest_cfg, bias, start)
    if fit is None:
        return ZeroDriftResult(rest, None, describe_fallback(cfg))
    rows = integrate_fit(t, a, g, rest_cfg, fit, start)
    tr = rest.trajectory
    # The rest track has a row for every integrated sample (not for those after gaps).
    rows_keep = np.isin(rows['stamp_ns'], tr.stamp_ns)
    cols = {k: v[rows_keep] for k, v in rows.items()}
    at = np.searchsorted(tr.stamp_ns, cols['stamp_ns'])
    for k in ('var_xy', 'var_yaw', 'var_v', 'var_yaw_rate', 'segment'):
        cols[k] = getattr(tr, k)[at]
    cols['cov'] = OdometryCovariance(*(np.asarray(getattr(tr.cov, f))[at]
                                       for f in COVARIANCE_FIELDS))
    cols['stationary'] = cols['stationary'].astype(bool)
    final = replace(bias, w_z=fit.w_z)
    if fit.segments:
        final = replace(final, a_fwd=fit.segments[-1].a_fwd, a_left=fit.segments[-1].a_left)
    return ZeroDriftResult(replace(rest, trajectory=Trajectory(**cols), final_bias=final), fit)
