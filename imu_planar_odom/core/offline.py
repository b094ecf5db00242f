"""
The pipeline of :mod:`imu_planar_odom.core.tracker` over whole arrays (offline ``track``).

Same rules, same numbers: non-finite samples and stamps not after the previous are dropped, a
jump back by more than ``time_jump_reset`` starts a new segment with its own calibration, the
rest window is found with :func:`find_rest_window`, gaps longer than ``max_dt`` integrate
nothing (dt = 0), and the algorithms run in their batch form (vectorised for Algorithm 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from imu_planar_odom.core.algorithms import ALGORITHMS, PlanarState
from imu_planar_odom.core.bias import find_rest_window, RestBias
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import covariance_batch, NoiseModel, yaw_rate_variance
from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.core.tracker import Counters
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
    """

    trajectory: Trajectory
    biases: list[RestBias]
    counters: Counters
    messages: list[str] = field(default_factory=list)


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
    counters = Counters(received=int(stamp_ns.shape[0]))
    finite = np.isfinite(accel).all(axis=1) & np.isfinite(gyro).all(axis=1)
    counters.non_finite = int((~finite).sum())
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
        cols = {k: np.concatenate([p[k] for p in parts]) for k in ('stamp_ns', 'segment')
                + _COLUMNS}
    else:
        cols = {k: np.zeros(0) for k in _COLUMNS}
        cols['stamp_ns'] = np.zeros(0, dtype=np.int64)
        cols['segment'] = np.zeros(0, dtype=np.int64)
    counters.calibrations = len(biases)
    return OfflineResult(Trajectory(**cols), biases, counters, messages)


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
    var_xy, var_yaw, var_v = covariance_batch(model, dt, out.v)
    ok = ~gap
    rows = {
        'stamp_ns': np.concatenate([t[:1], t[1:][ok]]),
        'x': out.x, 'y': out.y, 'yaw': out.yaw, 'v': out.v, 'yaw_rate': out.yaw_rate,
        'd': out.d, 'var_xy': var_xy, 'var_yaw': var_yaw, 'var_v': var_v,
    }
    first = {'x': start.x, 'y': start.y, 'yaw': start.yaw, 'v': start.v,
             'yaw_rate': start.yaw_rate, 'd': start.d, 'var_xy': 0.0, 'var_yaw': 0.0,
             'var_v': 0.0}
    for k in _COLUMNS[:-1]:
        rows[k] = np.concatenate([[first[k]], rows[k][ok]])
    rows['var_yaw_rate'] = np.full(rows['stamp_ns'].shape[0], yaw_rate_variance(model))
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
