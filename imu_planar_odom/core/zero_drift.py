"""
Drift-free accelerometer offsets fitted offline (``track --bias zero-drift``): beyond the paper.

The paper set its accelerometer offset by hand until the velocity stopped drifting. This fits
one per moving segment of a whole recording, so that the velocity is zero at every stop
(:func:`fit_zero_drift`), and integrates with them (:func:`integrate_fit`); a recording with
no still interval after the motion cannot be fitted. The method: docs/drift_control.md,
*Zero-drift offsets*.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from imu_planar_odom.core.algorithms import integrate, PlanarState
from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.core.segment import OffsetFit
from imu_planar_odom.core.stationary import make_detector
import numpy as np

#: The last still interval counts as the rest at the end when at most this much of the
#: recording follows it, s (the touch that stops a phone app's recording).
END_TAIL_S = 1.0
#: A still interval is a stop when the fitted speed in it stays within this, m/s (a cruise
#: at constant velocity reads like rest); so is the rest at the end, when what follows it
#: changes the velocity by no more.
END_SPEED = 0.1
#: A still run gives this much of each inner end to the moving segments beside it, s.
EDGE_S = 0.4


@dataclass(frozen=True)
class SegmentFit:
    """
    The offsets fitted to one moving segment.

    :param start_ns: stamp of the segment's first sample (the end of the stop before), ns.
    :param end_ns: stamp of its last sample (the start of the stop after), ns.
    :param a_fwd: forward offset, m/s² (base_link +x).
    :param a_left: leftward offset, m/s² (Algorithms 2 and 3; the rest window's for 1).
    """

    start_ns: int
    end_ns: int
    a_fwd: float
    a_left: float


@dataclass(frozen=True)
class ZeroDriftFit:
    """
    The zero-drift offsets of a recording.

    :param segments: one fit per moving segment, in time order.
    :param w_z: gyro offset, rad/s about +z (mean of the still samples).
    :param rest: the rest-window biases the fit started from.
    :param still: (N,) bool over the samples given: inside a stop.
    """

    segments: tuple[SegmentFit, ...]
    w_z: float
    rest: RestBias
    still: np.ndarray

    def describe(self, g0: float = 9.80665) -> list[str]:
        """Return one line per segment: fitted offsets beside the rest-window ones, in %."""
        r = self.rest
        count = len(self.segments)
        what = (f'{count} moving segment{"s" if count != 1 else ""} between stops' if count
                else 'no motion after the rest window: the pose holds')
        lines = [f'zero-drift: {what}; gyro offset '
                 f'w_z={self.w_z:+.6f} rad/s (rest window {r.w_z:+.6f}, '
                 f'{_pct(self.w_z, r.w_z)})']
        for k, s in enumerate(self.segments):
            lines.append(
                f'  segment {k + 1} ({(s.end_ns - s.start_ns) * 1e-9:.2f} s): a_fwd='
                f'{s.a_fwd:+.5f} m/s² ({s.a_fwd / g0 * 1e3:+.2f} mg; rest window '
                f'{r.a_fwd:+.5f}, {_pct(s.a_fwd, r.a_fwd)}), a_left={s.a_left:+.5f} m/s² '
                f'(rest window {r.a_left:+.5f}, {_pct(s.a_left, r.a_left)})')
        return lines


def _pct(fitted: float, rest: float) -> str:
    """Return how far the rest value is from the fitted one, in % of the fitted one."""
    if fitted == 0.0:
        return 'n/a'
    return f'rest off by {100.0 * (rest - fitted) / abs(fitted):+.0f} %'


def still_mask(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray, cfg: TrackerConfig,
               bias: RestBias) -> np.ndarray:
    """
    Return the samples that lie in a still window of :class:`StationaryDetector`.

    A window is still when its likelihood ratio favours rest (no prior odds: the whole
    recording is at hand, and the fit below checks each interval's speed).

    :param stamp_ns: (N,) int64 strictly increasing stamps, ns (no window bridges a gap over
        ``max_dt``).
    :param accel: (N, 3) m/s², phone frame; ``gyro`` (N, 3) rad/s.
    :param bias: the rest window's biases and noise.
    """
    detector = make_detector(cfg, bias)
    fwd, left = _body(accel, cfg)
    firsts, ends = [], []
    prev = None
    for k, (t, (ax, ay, az), (wx, wy, wz), f, lft) in enumerate(zip(
            stamp_ns.tolist(), accel.tolist(), gyro.tolist(), (fwd - bias.a_fwd).tolist(),
            (left - bias.a_left).tolist())):
        if prev is not None and t - prev > cfg.max_dt_ns:
            detector.reset()
        prev = t
        llr = detector.add(t, ax, ay, az, wx, wy, wz, f, lft)
        if llr is not None and llr > 0.0:
            firsts.append(detector.samples[0][0])
            ends.append(k)
    # Every sample of a still window is still: mark [first, end] of each.
    marks = np.zeros(stamp_ns.shape[0] + 1, dtype=np.int64)
    np.add.at(marks, np.searchsorted(stamp_ns, np.asarray(firsts, dtype=np.int64)), 1)
    np.add.at(marks, np.asarray(ends, dtype=np.int64) + 1, -1)
    return np.cumsum(marks[:-1]) > 0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Return the [first, last] index pairs of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(),
                    (np.flatnonzero(edges == -1) - 1).tolist()))


def _core(stamp_ns: np.ndarray, a: int, b: int, cfg: TrackerConfig, first: bool,
          last: bool) -> tuple[int, int]:
    """
    Return a still run shrunk by :data:`EDGE_S` at each inner end.

    The stillness test marks every sample of a still window, so a run's edges may hold the
    gentle end of a deceleration and the gentle onset of the next push: those are left to the
    moving segments, which integrate them. Shrinking by a whole window would also hand them
    still time under another offset (a track that tilts once moving); 0.4 s
    measured best on the simulated stop-and-go line and the LEGO tracks. A short run shrinks
    to its middle sample.
    """
    span = int(round(EDGE_S * 1e9))
    a2 = a if first else int(np.searchsorted(stamp_ns, stamp_ns[a] + span))
    b2 = b if last else int(np.searchsorted(stamp_ns, stamp_ns[b] - span, side='right')) - 1
    if a2 > b2:
        a2 = b2 = (a + b) // 2
    return a2, b2


def _rests_at_end(stamp_ns: np.ndarray, accel: np.ndarray, last: int, cfg: TrackerConfig,
                  rest: RestBias) -> bool:
    """
    Return True when the still run ending at sample ``last`` is the rest at the end.

    At most :data:`END_TAIL_S` of the recording may follow it, and what follows must not
    change the velocity by more than :data:`END_SPEED` (the touch that stops the app, not
    the braking after a cruise that read as still).
    """
    if stamp_ns[-1] - stamp_ns[last] > END_TAIL_S * 1e9:
        return False
    fwd, left = _body(accel[last:], cfg)
    dt = np.diff(stamp_ns[last:]) * 1e-9
    dv = complex((dt * (fwd[1:] - rest.a_fwd)).sum(), (dt * (left[1:] - rest.a_left)).sum())
    return abs(dv) <= END_SPEED


def _body(accel: np.ndarray, cfg: TrackerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Return the raw forward and leftward specific force, m/s² (base_link)."""
    return axis_map(cfg.forward_axis).to_body(accel[:, 0], accel[:, 1])


def _fit_segment(t: np.ndarray, fwd: np.ndarray, left: np.ndarray, w_z: np.ndarray,
                 cfg: TrackerConfig, rest: RestBias, w_bias: float) -> tuple[float, float]:
    """
    Return the (a_fwd, a_left) offsets that bring the segment's velocity back to zero.

    The segment is integrated from rest with the rest window's offsets, and the velocity at
    its end solved for the offset error (:class:`~imu_planar_odom.core.segment.OffsetFit`,
    as the live pipeline does at a stop); Algorithm 2 is fitted with the gyro heading (3). A
    segment that turned round gets the forward offset only.
    """
    dt_ns = np.diff(t)
    dt = np.where(dt_ns > cfg.max_dt_ns, 0.0, dt_ns * 1e-9)  # as the integration does
    if float(dt.sum()) <= 0.0:
        return rest.a_fwd, rest.a_left
    for number in ((1,) if cfg.algorithm == 1 else (3, 1)):
        out = integrate(number, dt, fwd[1:] - rest.a_fwd, left[1:] - rest.a_left,
                        w_z[1:] - w_bias)
        seg = OffsetFit(number, keep=False)
        for h, yaw in zip(dt.tolist(), out['yaw'].tolist()):
            seg.add(h, yaw)
        delta = seg.offset(float(out['v'][-1]), float(out['v_left'][-1]),
                           float(out['yaw'][-1]))
        if delta is not None:
            left_offset = rest.a_left + delta.imag if number == 3 else rest.a_left
            return rest.a_fwd + delta.real, left_offset
    return rest.a_fwd, rest.a_left


def fit_zero_drift(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                   cfg: TrackerConfig, rest: RestBias, start: int) -> ZeroDriftFit | None:
    """
    Fit the zero-drift offsets of one calibrated segment of a recording.

    :param stamp_ns: (N,) int64 strictly increasing stamps, ns.
    :param accel: (N, 3) m/s², phone frame; ``gyro`` (N, 3) rad/s.
    :param rest: the rest window's biases.
    :param start: index of the rest window's last sample (integration starts there).
    :returns: the fit, or ``None`` when no still interval follows the motion.
    """
    still = still_mask(stamp_ns, accel, gyro, cfg, rest)
    first = int(np.searchsorted(stamp_ns, rest.start_ns))
    still[first:start + 1] = True  # the rest window itself (not what came before it)
    runs = [r for r in _runs(still) if r[1] >= start and (
        stamp_ns[r[1]] - stamp_ns[r[0]] >= cfg.zupt_window * 1e9 or r[0] <= start)]
    n = stamp_ns.shape[0]
    if len(runs) == 1 and runs[0][1] == n - 1:
        # All rest after the calibration: nothing moved, nothing to fit; the pose holds.
        sel = still[start:] & (accel[start:, 2] > 0.0)
        w = float(gyro[start:, 2][sel].mean()) if sel.any() else rest.w_z
        return ZeroDriftFit((), w, rest, still)
    if len(runs) < 2 or not _rests_at_end(stamp_ns, accel, runs[-1][1], cfg, rest):
        return None
    runs = [_core(stamp_ns, a, b, cfg, first=a <= start, last=b == runs[-1][1])
            for a, b in runs]
    fwd, left = _body(accel, cfg)
    up = accel[:, 2] > 0.0
    stops = [runs[0], runs[-1]]
    while True:
        stop_mask = np.zeros(n, dtype=bool)
        for a, b in stops:
            stop_mask[a:b + 1] = True
        sel = stop_mask & up
        w_bias = float(gyro[sel, 2].mean()) if sel.any() else rest.w_z
        fits = []
        for (a0, a1), (b0, _) in zip(stops[:-1], stops[1:]):
            fits.append((a1, b0, *_fit_segment(stamp_ns[a1:b0 + 1], fwd[a1:b0 + 1],
                                               left[a1:b0 + 1], gyro[a1:b0 + 1, 2], cfg,
                                               rest, w_bias)))
        fit = ZeroDriftFit(tuple(SegmentFit(int(stamp_ns[a]), int(stamp_ns[b]), f, lft)
                                 for a, b, f, lft in fits), w_bias, rest, stop_mask)
        rows = integrate_fit(stamp_ns, accel, gyro, cfg, fit, start)
        speed = np.zeros(n)  # |velocity|, m/s, at every sample under the fit
        speed[start:] = np.hypot(rows['v'], rows['v_left'])
        added = [r for r in runs if r not in stops
                 and float(speed[r[0]:r[1] + 1].max()) <= END_SPEED]
        if not added:
            return fit
        stops = sorted(stops + added)


def integrate_fit(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                  cfg: TrackerConfig, fit: ZeroDriftFit, start: int) -> dict[str, np.ndarray]:
    """
    Integrate from sample ``start`` on with the fitted offsets; hold the pose in stops.

    :returns: columns ``stamp_ns``, ``x``, ``y``, ``yaw``, ``v``, ``v_left``, ``yaw_rate``,
        ``d``, ``stationary`` for the samples ``start`` .. N-1 (gaps over ``max_dt`` integrate
        nothing, as in :func:`imu_planar_odom.core.offline.track_arrays`).
    """
    t = stamp_ns[start:]
    n = t.shape[0]
    fwd, left = _body(accel[start:], cfg)
    wz = gyro[start:, 2] - fit.w_z
    dt_ns = np.diff(t)
    dt = np.concatenate([[0.0], np.where(dt_ns > cfg.max_dt_ns, 0.0, dt_ns * 1e-9)])
    b_fwd = np.full(n, fit.rest.a_fwd)
    b_left = np.full(n, fit.rest.a_left)
    moving = np.zeros(n, dtype=bool)
    for s in fit.segments:
        sel = (t > s.start_ns) & (t <= s.end_ns)
        b_fwd[sel], b_left[sel] = s.a_fwd, s.a_left
        moving |= sel
    cols = {k: np.zeros(n) for k in ('x', 'y', 'yaw', 'v', 'v_left', 'yaw_rate', 'd')}
    state = PlanarState(yaw=cfg.initial_yaw)
    k = 0
    edges = np.flatnonzero(np.diff(np.concatenate([[False], moving, [False]]).astype(np.int8)))
    bounds = list(zip(edges[::2], edges[1::2]))
    for a, b in bounds + [(n, n)]:
        for name in ('x', 'y', 'yaw', 'd'):  # held through the stop before
            cols[name][k:a] = getattr(state, name)
        if a >= n:
            break
        out = integrate(cfg.algorithm, dt[a:b], fwd[a:b] - b_fwd[a:b], left[a:b] - b_left[a:b],
                        wz[a:b], replace(state, v=0.0, v_left=0.0, yaw_rate=0.0), cfg.min_speed)
        for name in ('x', 'y', 'yaw', 'v', 'v_left', 'yaw_rate', 'd'):
            cols[name][a:b] = out[name]
        state = PlanarState(x=float(out['x'][-1]), y=float(out['y'][-1]),
                            yaw=float(out['yaw'][-1]), d=float(out['d'][-1]))
        k = b
    cols['stamp_ns'] = t
    cols['stationary'] = ~moving
    return cols
