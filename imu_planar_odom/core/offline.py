"""
The pipeline of :mod:`imu_planar_odom.core.tracker` over whole arrays (offline ``track``).

Same rules, same numbers: non-finite samples and stamps not after the previous are dropped, a
jump back by more than ``time_jump_reset`` starts a new segment with its own calibration, the
rest window is found with :func:`find_rest_window`, gaps longer than ``max_dt`` integrate
nothing (dt = 0), and the algorithms run in their batch form (vectorised for Algorithm 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from imu_planar_odom.core.algorithms import ALGORITHMS, PlanarState, STATE_FIELDS
from imu_planar_odom.core.bias import find_rest_window, RestBias
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import (COVARIANCE_FIELDS, error_covariance_batch,
                                             NoiseModel, OdometryCovariance, yaw_rate_variance)
from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.core.tracker import Counters, PlanarTracker, Status, Stretch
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


_COLUMNS = ('x', 'y', 'yaw', 'v', 'yaw_rate', 'd', 'var_xy', 'var_yaw', 'var_v',
            'var_yaw_rate')


def track_arrays(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                 cfg: TrackerConfig) -> OfflineResult:
    """
    Calibrate and integrate a whole recording.

    :param stamp_ns: (N,) int64 stamps, ns, in arrival order.
    :param accel: (N, 3) specific force, m/s², phone frame.
    :param gyro: (N, 3) angular rate, rad/s, phone frame.
    :param cfg: the settings; identical to the node's for identical results.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    accel = np.asarray(accel, dtype=np.float64)
    gyro = np.asarray(gyro, dtype=np.float64)
    if cfg.zupt:
        return track_streaming(stamp_ns, accel, gyro, cfg)
    counters = Counters(received=int(stamp_ns.shape[0]))
    finite = np.isfinite(accel).all(axis=1) & np.isfinite(gyro).all(axis=1)
    counters.non_finite = int((~finite).sum())
    counters.zero_stamp = int((finite & (stamp_ns <= 0)).sum())
    finite &= stamp_ns > 0
    t_all, a_all, g_all = stamp_ns[finite], accel[finite], gyro[finite]
    parts: list[dict[str, np.ndarray]] = []
    biases: list[RestBias] = []
    messages: list[str] = []
    start = 0
    while start < t_all.shape[0]:
        t = t_all[start:]
        prev = np.maximum.accumulate(t)
        prev = np.concatenate([[t[0]], prev[:-1]])
        jumps = np.flatnonzero(t < prev - cfg.time_jump_reset_ns)
        end = int(jumps[0]) if jumps.size else t.shape[0]
        keep = np.ones(end, dtype=bool)
        keep[1:] = t[1:end] > prev[1:end]
        counters.not_after += int((~keep).sum())
        sl = slice(start, start + end)
        seg = _track_segment(t_all[sl][keep], a_all[sl][keep], g_all[sl][keep], cfg, counters,
                             messages, len(biases))
        if seg is not None:
            bias, rows = seg
            biases.append(bias)
            parts.append(rows)
        if jumps.size:
            counters.time_jumps += 1
            messages.append('time jumped back by more than time_jump_reset '
                            f'{cfg.time_jump_reset:g} s: calibrating again')
        start += end
    if parts:
        cols = {k: np.concatenate([p[k] for p in parts]) for k in ('stamp_ns', 'segment',
                                                                   'v_left') + _COLUMNS}
        cols['cov'] = OdometryCovariance(*(np.concatenate([getattr(p['cov'], f) for p in parts])
                                           for f in COVARIANCE_FIELDS))
    else:
        cols = {k: np.zeros(0) for k in _COLUMNS + ('v_left',)}
        cols['stamp_ns'] = np.zeros(0, dtype=np.int64)
        cols['segment'] = np.zeros(0, dtype=np.int64)
    counters.calibrations = len(biases)
    return OfflineResult(Trajectory(**cols), biases, counters, messages,
                         final_bias=biases[-1] if biases else None)


#: Samples offered to :meth:`PlanarTracker.take` at a time: twice the last offer if it took
#: all, else a quarter more than the last run between two decisions in the same state (moving
#: or held), within these bounds (its cost grows with what it is offered, not what it takes).
TAKE_BLOCK, TAKE_BLOCK_MIN = 16384, 256
#: Samples stepped one by one after :meth:`PlanarTracker.take` took none, before it is
#: offered more (near a stop's beginning or end, where every sample is a decision).
TAKE_BACKOFF = 8

_Kept = tuple[int, PlanarState, float, float, float, 'OdometryCovariance | None', bool, int,
              float]


def _kept_columns(kept: list[_Kept]) -> dict[str, object]:
    """Return the columns of the poses of single steps (stamp, state, variances, ...)."""
    n = len(kept)

    def column(i: int, dtype: type) -> np.ndarray:
        """Return field ``i`` of every kept tuple as an array."""
        return np.fromiter((row[i] for row in kept), dtype=dtype, count=n)

    cols: dict[str, object] = {
        k: np.fromiter((getattr(row[1], k) for row in kept), dtype=np.float64, count=n)
        for k in STATE_FIELDS}
    cols.update(stamp_ns=column(0, np.int64), var_xy=column(2, np.float64),
                var_yaw=column(3, np.float64), var_v=column(4, np.float64),
                stationary=column(6, bool), segment=column(7, np.int64),
                var_yaw_rate=column(8, np.float64))
    covs = [row[5] for row in kept]
    cols['cov'] = OdometryCovariance(*(np.asarray([0.0 if c is None else float(getattr(c, f))
                                                   for c in covs], dtype=np.float64)
                                       for f in COVARIANCE_FIELDS))
    return cols


def _stretch_columns(got: Stretch, segment: int, rate_var: float) -> dict[str, object]:
    """Return the columns of the poses :meth:`PlanarTracker.take` made at once."""
    n = len(got)
    cols: dict[str, object] = {k: getattr(got, k) for k in (
        'stamp_ns', 'x', 'y', 'yaw', 'v', 'yaw_rate', 'd', 'v_left', 'var_xy', 'var_yaw',
        'var_v')}
    cols.update(stationary=np.full(n, got.stationary), segment=np.full(n, segment),
                var_yaw_rate=np.full(n, rate_var), cov=got.cov)
    return cols


def track_streaming(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                    cfg: TrackerConfig, start_bias: RestBias | None = None,
                    fast: bool = True) -> OfflineResult:
    """
    Run the node's streaming pipeline over arrays (the same numbers, bit for bit).

    Zero-velocity updates make the integration depend on its own past decisions, so with
    ``zupt`` the offline tools run exactly what the node runs: :meth:`PlanarTracker.step`
    per sample where a decision may fall, :meth:`PlanarTracker.take` (its batch twin, equal to
    the last bit) over the runs of samples between.

    :param start_bias: skip the rest window and start from these biases (a bias file).
    :param fast: use :meth:`PlanarTracker.take`; False steps every sample (the reference the
        tests compare against).
    """
    tracker = PlanarTracker(cfg, start_bias=start_bias)
    biases: list[RestBias] = []
    messages: list[str] = []
    stops: list[str] = []
    # Per pose: stamp, state, variances, covariance, held, segment, yaw-rate variance; the
    # columns are taken at the end (cheaper than appending to a list per column).
    kept: list[_Kept] = []
    rate_var = 0.0
    step = tracker.step
    calibrated, gap = Status.CALIBRATED, Status.GAP
    parts: list[dict[str, object]] = []  # columns of the poses so far, in order
    n = stamp_ns.shape[0]
    fast = fast and cfg.zupt and cfg.algorithm == 1
    if fast:  # rows are converted one at a time where they are stepped
        stamps, rows_a, rows_g = stamp_ns, accel, gyro
    else:
        stamps, rows_a, rows_g = stamp_ns.tolist(), accel.tolist(), gyro.tolist()
    i = 0
    wait = 0
    blocks = {True: TAKE_BLOCK_MIN, False: TAKE_BLOCK_MIN}
    run = 0  # samples taken in the current run of takes
    while i < n:
        if fast and wait == 0:
            holding = tracker.holding
            block = blocks[holding]
            got = tracker.take(stamp_ns[i:i + block], accel[i:i + block], gyro[i:i + block])
            if got is not None:
                parts.append(_kept_columns(kept))
                kept = []
                parts.append(_stretch_columns(got, len(biases) - 1, rate_var))
                i += len(got)
                run += len(got)
                if len(got) == block:  # took all: offer twice as much
                    blocks[holding] = min(TAKE_BLOCK, 2 * block)
                else:  # a decision ended the run: its sample is stepped, the next run sized
                    blocks[holding] = min(TAKE_BLOCK, max(TAKE_BLOCK_MIN, run * 5 // 4))
                    run = 0
                    wait = 1
                continue
            run = 0
            wait = TAKE_BACKOFF
        if wait:
            wait -= 1
        if fast:
            t, a, g = int(stamps[i]), rows_a[i].tolist(), rows_g[i].tolist()
        else:
            t, a, g = stamps[i], rows_a[i], rows_g[i]
        i += 1
        u = step(t, a[0], a[1], a[2], g[0], g[1], g[2])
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
            kept.append((t, u.state, u.var_xy, u.var_yaw, u.var_v, u.cov, u.stationary,
                         len(biases) - 1, rate_var))
    parts.append(_kept_columns(kept))
    arrays: dict[str, object] = {k: np.concatenate([p[k] for p in parts])
                                 for k in parts[0] if k != 'cov'}
    arrays['cov'] = OdometryCovariance(*(np.concatenate([getattr(p['cov'], f) for p in parts])
                                         for f in COVARIANCE_FIELDS))
    return OfflineResult(Trajectory(**arrays), biases, tracker.counters, messages, stops,
                         tracker.bias)


def _track_segment(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, cfg: TrackerConfig,
                   counters: Counters, messages: list[str], index: int
                   ) -> tuple[RestBias, dict[str, np.ndarray]] | None:
    """Calibrate and integrate one segment of strictly increasing stamps."""
    c, bias, refusals = find_rest_window(t, accel, gyro, cfg)
    counters.face_down += len(refusals)
    messages.extend(refusals)
    if bias is None:
        return None
    rows, gaps = _integrate(t[c:], accel[c:], gyro[c:], cfg, bias)
    counters.gaps += gaps
    counters.integrated += rows['stamp_ns'].shape[0] - 1
    rows['segment'] = np.full(rows['stamp_ns'].shape[0], index, dtype=np.int64)
    return bias, rows


def _integrate(t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, cfg: TrackerConfig,
               bias: RestBias) -> tuple[dict[str, np.ndarray], int]:
    """Integrate from the sample at ``t[0]`` on with ``bias``; return the rows and the gaps."""
    accel, gyro = accel[1:], gyro[1:]
    dt_ns = np.diff(t)
    gap = dt_ns > cfg.max_dt_ns
    dt = np.where(gap, 0.0, dt_ns.astype(np.float64) * 1e-9)
    m = axis_map(cfg.forward_axis)
    a_fwd = m.fx * accel[:, 0] + m.fy * accel[:, 1] - bias.a_fwd
    a_left = m.lx * accel[:, 0] + m.ly * accel[:, 1] - bias.a_left
    w_z = gyro[:, 2] - bias.w_z
    start = PlanarState(yaw=cfg.initial_yaw)
    out = ALGORITHMS[cfg.algorithm].batch(dt, a_fwd, a_left, w_z, start, cfg.min_speed)
    model = NoiseModel.from_bias(bias, cfg.algorithm, cfg.min_speed)
    cov, _ = error_covariance_batch(model, dt, out, start)
    var_xy, var_yaw, var_v = cov.var_xy, cov.yaw_yaw, cov.v_v
    ok = ~gap
    rows = {
        'stamp_ns': np.concatenate([t[:1], t[1:][ok]]),
        'x': out.x, 'y': out.y, 'yaw': out.yaw, 'v': out.v, 'yaw_rate': out.yaw_rate,
        'd': out.d, 'var_xy': var_xy, 'var_yaw': var_yaw, 'var_v': var_v,
        'v_left': out.v_left if out.v_left is not None else np.zeros(out.v.shape[0]),
    }
    first = {'x': start.x, 'y': start.y, 'yaw': start.yaw, 'v': start.v,
             'yaw_rate': start.yaw_rate, 'd': start.d, 'var_xy': 0.0, 'var_yaw': 0.0,
             'var_v': 0.0}
    first['v_left'] = start.v_left
    for k in _COLUMNS[:-1] + ('v_left',):
        rows[k] = np.concatenate([[first[k]], rows[k][ok]])
    rows['var_yaw_rate'] = np.full(rows['stamp_ns'].shape[0], yaw_rate_variance(model))
    # The start pose is known exactly (the origin): zero covariance there.
    rows['cov'] = OdometryCovariance(*(np.concatenate([[0.0], np.asarray(getattr(cov, f))[ok]])
                                       for f in COVARIANCE_FIELDS))
    return rows, int(gap.sum())


def integrate_with_bias(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                        cfg: TrackerConfig, bias: RestBias) -> Trajectory:
    """
    Integrate a recording with given biases from its first sample on (no calibration).

    This is the integration :func:`track_arrays` runs after its rest window, with the biases
    chosen by the caller: for example a calibration's own (``stamp_ns`` starting at its
    ``end_ns``), none, or twice it, as in the paper's fig. 4.

    :param stamp_ns: (N,) int64 strictly increasing stamps, ns; the pose starts at the origin
        at ``stamp_ns[0]``.
    :param accel: (N, 3) specific force, m/s², phone frame.
    :param gyro: (N, 3) angular rate, rad/s, phone frame.
    :param bias: a_fwd, a_left (m/s², base_link) and w_z (rad/s) to subtract, with the noise
        that sets the covariance.
    """
    rows, _ = _integrate(np.asarray(stamp_ns, dtype=np.int64), np.asarray(accel, np.float64),
                         np.asarray(gyro, np.float64), cfg, bias)
    rows['segment'] = np.zeros(rows['stamp_ns'].shape[0], dtype=np.int64)
    return Trajectory(**rows)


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
