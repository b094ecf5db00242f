"""
Synthetic planar motion with exact ground truth, and an ideal sampler for tests.

A :class:`Motion` is a body speed v(t) (m/s, along base_link +x) and a yaw rate w(t) (rad/s
about +z) of the time since the motion starts: speeds as raised-cosine steps
(:class:`SpeedProfile`), tracks as straights and arcs (:class:`TrackLayout`); optionally a
lateral speed, the phone's roll and pitch, and a vertical acceleration
(:mod:`imu_planar_odom.sim.attitude`, :mod:`imu_planar_odom.sim.perturb`). :func:`truth_at`
integrates its ground truth; :func:`simulate` is the ideal sampler (one clock, constant biases,
Gaussian noise) that unit tests use, and :mod:`imu_planar_odom.sim.phone` samples the same
motions the way a phone does. The model: docs/simulator.md, *Scenarios*.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.io.recording import ImuRecording
import numpy as np

#: Standard gravity g0, m/s².
G = 9.80665
ProfileFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Motion:
    """
    A planar motion after a rest: functions of time since motion start (s).

    :param name: short label.
    :param duration: length of the motion, s (the phone is at rest afterwards).
    :param speed: v(t), m/s; must be 0 at t = 0.
    :param accel: dv/dt, m/s².
    :param yaw_rate: w(t), rad/s about +z.
    :param lateral_speed: v_left(t), m/s along base_link +y (None: 0).
    :param lateral_accel: dv_left/dt, m/s² (given with ``lateral_speed``).
    :param roll: the phone's roll(t), rad, about its y axis (None: level; see
        :mod:`.attitude`); defined on [0, duration], held outside.
    :param pitch: the phone's pitch(t), rad, about its x axis.
    :param roll_rate: d roll/dt, rad/s (given with ``roll`` and ``pitch``).
    :param pitch_rate: d pitch/dt, rad/s.
    :param vertical_accel: linear acceleration along the level +z, m/s² (None: 0).
    :param intervals: ``(t0, t1)`` s of each stretch of motion (None: found from the speeds,
        :func:`moving_intervals`).
    """

    name: str
    duration: float
    speed: ProfileFn
    accel: ProfileFn
    yaw_rate: ProfileFn
    lateral_speed: ProfileFn | None = None
    lateral_accel: ProfileFn | None = None
    roll: ProfileFn | None = None
    pitch: ProfileFn | None = None
    roll_rate: ProfileFn | None = None
    pitch_rate: ProfileFn | None = None
    vertical_accel: ProfileFn | None = None
    intervals: tuple[tuple[float, float], ...] | None = None

    @property
    def tilted(self) -> bool:
        """Whether the phone leaves the level plane (roll, pitch or a vertical acceleration)."""
        return self.roll is not None or self.vertical_accel is not None


@dataclass(frozen=True)
class SensorErrors:
    """
    Sensor imperfections added to the ideal readings (phone frame).

    :param accel_bias: constant a_x, a_y, a_z bias, m/s².
    :param gyro_bias: constant w_x, w_y, w_z bias, rad/s.
    :param accel_noise: white-noise standard deviation per accelerometer axis, m/s².
    :param gyro_noise: white-noise standard deviation per gyroscope axis, rad/s.
    """

    accel_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_noise: float = 0.0
    gyro_noise: float = 0.0


@dataclass(frozen=True)
class Truth:
    """
    Ground truth at the sample stamps: x, y (m, odom), yaw (rad), v (m/s), d (m).

    odom is base_link at motion start; heading starts at ``initial_yaw``. ``v`` is the body
    speed along base_link +x, ``d`` the path length. :func:`truth_at` fills the optional
    arrays too: ``v_left`` (m/s along base_link +y), the phone's ``roll`` and ``pitch`` (rad,
    :mod:`.attitude`) and ``moving`` (bool: inside one of the motion's intervals).
    """

    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    d: np.ndarray
    v_left: np.ndarray | None = None
    roll: np.ndarray | None = None
    pitch: np.ndarray | None = None
    moving: np.ndarray | None = None


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Return a raised-cosine step from 0 (t <= t0) to 1 (t >= t1)."""
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def _ramp_rate(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Return the time derivative of :func:`_ramp`, 1/s."""
    inside = (t > t0) & (t < t1)
    u = (t - t0) / (t1 - t0)
    return np.where(inside, 0.5 * np.pi * np.sin(np.pi * u) / (t1 - t0), 0.0)


def _ramp_integral(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Return the integral of :func:`_ramp` from t0 to t, s."""
    span = t1 - t0
    u = np.clip(t - t0, 0.0, span)
    inside = u / 2.0 - span / (2.0 * np.pi) * np.sin(np.pi * u / span)
    return inside + np.maximum(t - t1, 0.0)


@dataclass(frozen=True)
class SpeedProfile:
    """
    A speed v(t) that is a sum of raised-cosine steps, with its rate and distance exact.

    :param steps: ``(t0, t1, dv)`` per step: the speed changes by ``dv`` m/s between ``t0``
        and ``t1`` s (time since motion start), smoothly (zero acceleration at both ends).
    """

    steps: tuple[tuple[float, float, float], ...]

    @property
    def duration(self) -> float:
        """End of the last step, s."""
        return max(t1 for _, t1, _ in self.steps)

    def speed(self, t: np.ndarray) -> np.ndarray:
        """Return v(t), m/s."""
        return sum((dv * _ramp(t, t0, t1) for t0, t1, dv in self.steps), np.zeros_like(t))

    def accel(self, t: np.ndarray) -> np.ndarray:
        """Return dv/dt, m/s²."""
        return sum((dv * _ramp_rate(t, t0, t1) for t0, t1, dv in self.steps),
                   np.zeros_like(t))

    def distance(self, t: np.ndarray) -> np.ndarray:
        """Return the distance travelled since t = 0, m (signed with the speed)."""
        return sum((dv * _ramp_integral(t, t0, t1) for t0, t1, dv in self.steps),
                   np.zeros_like(t))


def trapezoid(v_max: float, t_up: float, t_cruise: float, t_down: float) -> SpeedProfile:
    """Return a smooth start to ``v_max`` (m/s) in ``t_up`` s, ``t_cruise`` s at it, a stop."""
    end = t_up + t_cruise
    return SpeedProfile(((0.0, t_up, v_max), (end, end + t_down, -v_max)))


def run_profile(v_max: float, distance: float, t_up: float, t_down: float) -> SpeedProfile:
    """
    Return a start from rest to ``v_max`` (m/s) in ``t_up`` s, a cruise, and a stop in ``t_down``.

    The cruise is as long as needed to cover ``distance`` m in all (each ramp covers
    ``v_max·t/2``).
    """
    cruise = distance / v_max - 0.5 * (t_up + t_down)
    if cruise < 0.0:
        raise ValueError(f'{distance:g} m is too short for ramps of {t_up:g} s and {t_down:g} s '
                         f'at {v_max:g} m/s')
    return trapezoid(v_max, t_up, cruise, t_down)


@dataclass(frozen=True)
class TrackLayout:
    """
    A planar track as straights and arcs: curvature κ over arc length s.

    :param segments: ``(length, curvature)`` per piece, m and 1/m (positive turns left,
        0 for a straight).
    """

    segments: tuple[tuple[float, float], ...]

    @property
    def length(self) -> float:
        """Total length, m."""
        return float(sum(length for length, _ in self.segments))

    def curvature(self, s: np.ndarray) -> np.ndarray:
        """Return κ(s), 1/m, at arc lengths ``s`` (the last piece continues beyond the end)."""
        ends = np.cumsum([length for length, _ in self.segments])
        k = np.clip(np.searchsorted(ends, s, side='right'), 0, len(self.segments) - 1)
        return np.asarray([c for _, c in self.segments])[k]

    def ride(self, name: str, profile: SpeedProfile) -> Motion:
        """Return the motion of a vehicle on this track with speed ``profile``."""
        return Motion(name, profile.duration, profile.speed, profile.accel,
                      lambda t: self.curvature(profile.distance(t)) * profile.speed(t))


def straight(v_max: float = 0.5, t_ramp: float = 1.0, t_cruise: float = 3.0) -> Motion:
    """Return a straight run along the forward axis: start, cruise at ``v_max`` m/s, stop."""
    p = trapezoid(v_max, t_ramp, t_cruise, t_ramp)
    return Motion('straight', p.duration, p.speed, p.accel, lambda t: np.zeros_like(t))


def circle(radius: float = 0.22, v_max: float = 1.0, turns: float = 10.0, t_ramp: float = 1.0,
           left: bool = True) -> Motion:
    """
    Return a circle of ``radius`` m at yaw rate v/R: ``turns`` full turns at cruise speed.

    :param turns: full turns at cruise speed ``v_max`` (m/s), besides the ramps.
    :param left: counter-clockwise seen from above (w_z > 0) when true.
    """
    p = trapezoid(v_max, t_ramp, turns * 2.0 * math.pi * radius / v_max, t_ramp)
    sign = 1.0 if left else -1.0
    return Motion('circle', p.duration, p.speed, p.accel, lambda t: sign * p.speed(t) / radius)


def wheel(radius: float = 0.22, v_max: float = 1.0, turns: int = 10) -> Motion:
    """
    Return the paper's bicycle wheel: spun up over 90°, ``turns`` free turns, braked over 270°.

    "The wheel was accelerated by hand from resting position for approximately 90 degrees and
    after ten free-drive rotations smoothly braked and stopped at the starting position angle"
    (paper, section 3): the phone goes round a circle of ``radius`` m counter-clockwise, at
    ``v_max`` m/s while free (no friction), ``turns + 1`` turns in all.
    """
    quarter = 0.5 * math.pi * radius
    profile = run_profile(v_max, (turns + 1) * 2.0 * math.pi * radius, 2.0 * quarter / v_max,
                          2.0 * 3.0 * quarter / v_max)
    return Motion('wheel', profile.duration, profile.speed, profile.accel,
                  lambda t: profile.speed(t) / radius)


def loop(side: float = 1.0, v_max: float = 0.4, corner_s: float = 1.5) -> Motion:
    """
    Return a closed rounded square: four sides of about ``side`` m and four left turns.

    Speed rises once to ``v_max`` (m/s) and falls at the end; each 90° turn takes
    ``corner_s`` seconds with a raised-cosine yaw rate.
    """
    t_ramp = 1.0
    t_side = side / v_max
    # Start and stop in the middle of a side; the ramps cover v_max·t_ramp/2 each, so the
    # half sides take t_side/2 - t_ramp/2 at full speed besides their ramp. Turn k (0..3)
    # starts after half a side, then k more turns and sides: the loop closes by symmetry.
    starts = [t_ramp * 0.5 + t_side * 0.5 + k * (t_side + corner_s) for k in range(4)]
    t_cruise = starts[-1] + corner_s + t_side * 0.5 - t_ramp * 0.5 - t_ramp
    p = trapezoid(v_max, t_ramp, t_cruise, t_ramp)

    def yaw_rate(t: np.ndarray) -> np.ndarray:
        w = np.zeros_like(t)
        for t0 in starts:
            w += (math.pi / 2.0) * _ramp_rate(t, t0, t0 + corner_s)
        return w

    return Motion('loop', p.duration, p.speed, p.accel, yaw_rate)


def lego_inner_layout(radius: float = 0.4, waist_deg: float = 22.5) -> TrackLayout:
    """
    Return the paper's inner LEGO track (fig. 1, a "babuška"): a closed track with a waist.

    Start in the middle of the bottom straight, heading odom +x. Each side climbs through a
    left curve of 90° + ``waist_deg``, an inward straight, a right curve of 2·``waist_deg``
    (the waist), an outward straight and a left curve of 90° + ``waist_deg`` to the top
    straight; the other side mirrors it. Curves have ``radius`` m (LEGO curves come in
    22.5° pieces); the top straight is as long as closes the track (about 7.1 m in all).
    """
    b = math.radians(waist_deg)
    bottom, inward, outward = 0.45, 0.55, 0.30
    top = bottom + (outward - inward) * math.sin(b)  # x closes by the mirror symmetry
    k = 1.0 / radius
    side = ((bottom, 0.0), ((0.5 * math.pi + b) * radius, k), (inward, 0.0),
            (2.0 * b * radius, -k), (outward, 0.0), ((0.5 * math.pi + b) * radius, k),
            (top, 0.0))
    return TrackLayout(side + side[::-1])


def lego_inner(v_max: float = 0.3) -> Motion:
    """Return one lap of the inner LEGO track from rest to rest at the start, at ``v_max`` m/s."""
    layout = lego_inner_layout()
    return layout.ride('lego-inner', run_profile(v_max, layout.length, 2.0, 2.0))


def figure8(radius: float = 0.5, v_max: float = 0.35) -> Motion:
    """
    Return one lap of a figure of eight: a left loop and a right loop of ``radius`` m.

    The loops touch at the start, where the heading is odom +x; speed ``v_max`` m/s.
    """
    layout = TrackLayout(((2.0 * math.pi * radius, 1.0 / radius),
                          (2.0 * math.pi * radius, -1.0 / radius)))
    return layout.ride('figure8', run_profile(v_max, layout.length, 1.5, 1.5))


def stop_and_go(pushes: int = 5, push_m: float = 1.0, v_peak: float = 0.5,
                stop_s: float = 1.5) -> Motion:
    """
    Return a straight line in ``pushes`` pushes of ``push_m`` m each, with stops between.

    Each push is a bell of peak ``v_peak`` m/s (a raised-cosine rise and fall, each taking
    ``push_m / v_peak`` s); the phone rests ``stop_s`` s between pushes.
    """
    half = push_m / v_peak
    steps = []
    for k in range(pushes):
        t0 = k * (2.0 * half + stop_s)
        steps += [(t0, t0 + half, v_peak), (t0 + half, t0 + 2.0 * half, -v_peak)]
    profile = SpeedProfile(tuple(steps))
    return Motion('stopgo', profile.duration, profile.speed, profile.accel,
                  lambda t: np.zeros_like(t))


def body_to_phone(a_fwd: np.ndarray, a_left: np.ndarray, forward_axis: str
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Return the phone's (a_x, a_y), m/s², from body (forward, left) components."""
    m = axis_map(forward_axis)  # orthonormal: its transpose inverts it
    return m.fx * a_fwd + m.lx * a_left, m.fy * a_fwd + m.ly * a_left


def ideal_readings(motion: Motion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the ideal body readings (a_fwd, a_left in m/s², w_z in rad/s) at ``t``.

    :param t: time since the motion start, s; zero outside the motion (the phone rests).
    """
    tm = np.clip(t, 0.0, motion.duration)
    moving = (t > 0.0) & (t < motion.duration)
    v = np.where(moving, motion.speed(tm), 0.0)
    a_fwd = np.where(moving, motion.accel(tm), 0.0)
    w = np.where(moving, motion.yaw_rate(tm), 0.0)
    if motion.lateral_speed is None:
        return a_fwd, v * w, w
    # Body frame turning at w: a_fwd = dv/dt - v_left·w, a_left = dv_left/dt + v·w.
    v_left = np.where(moving, motion.lateral_speed(tm), 0.0)
    a_left = np.where(moving, motion.lateral_accel(tm), 0.0)
    return a_fwd - v_left * w, a_left + v * w, w


def simulate(motion: Motion, rate_hz: float = 100.0, rest_s: float = 2.0,
             rest_after_s: float = 1.0, errors: SensorErrors | None = None,
             forward_axis: str = '+y', initial_yaw: float = 0.0, seed: int = 0,
             start_ns: int = 1_700_000_000_000_000_000, oversample: int = 50
             ) -> tuple[ImuRecording, Truth]:
    """
    Return an ideal recording of ``motion`` after ``rest_s`` s at rest, and its ground truth.

    One clock for both sensors, constant biases and Gaussian noise only (see
    :mod:`imu_planar_odom.sim.phone` for a phone's errors).

    :param rate_hz: sample rate, Hz (stamps in integer ns).
    :param rest_after_s: rest after the motion, s.
    :param errors: biases and noise (none by default).
    :param forward_axis: which phone axis points forward (see :mod:`imu_planar_odom.core.frames`).
    :param initial_yaw: heading of the truth at motion start, rad.
    :param seed: seed of the noise generator.
    :param start_ns: stamp of the first sample, UTC epoch ns.
    :param oversample: refinement of the ground-truth integration grid.
    """
    err = errors or SensorErrors()
    n = int(round((rest_s + motion.duration + rest_after_s) * rate_hz)) + 1
    step_ns = int(round(1e9 / rate_hz))
    stamp_ns = start_ns + np.arange(n, dtype=np.int64) * step_ns
    t = (stamp_ns - start_ns) * 1e-9 - rest_s
    from imu_planar_odom.sim.attitude import ideal_accel, ideal_gyro

    rng = np.random.default_rng(seed)
    accel = ideal_accel(motion, t, forward_axis) + np.asarray(err.accel_bias)
    gyro = ideal_gyro(motion, t) + np.asarray(err.gyro_bias)
    accel += rng.normal(0.0, err.accel_noise, (n, 3)) if err.accel_noise > 0 else 0.0
    gyro += rng.normal(0.0, err.gyro_noise, (n, 3)) if err.gyro_noise > 0 else 0.0
    rec = ImuRecording(stamp_ns=stamp_ns, accel=accel, gyro=gyro, source_format='simulated',
                       time_base=f'simulated {rate_hz:g} Hz clock', sources=(motion.name,))
    return rec, truth_at(motion, stamp_ns, start_ns + int(round(rest_s * 1e9)), initial_yaw,
                         1.0 / (rate_hz * oversample))


def moving_intervals(motion: Motion, grid_s: float = 1e-3) -> tuple[tuple[float, float], ...]:
    """
    Return ``motion.intervals``, or the stretches (s) where a speed or the yaw rate is not 0.

    Found on a grid of ``grid_s`` s (each end within one step of the exact one).
    """
    if motion.intervals is not None:
        return motion.intervals
    fine = np.arange(0.0, motion.duration + grid_s, grid_s)
    tc = np.clip(fine, 0.0, motion.duration)
    active = (np.abs(motion.speed(tc)) > 1e-9) | (np.abs(motion.yaw_rate(tc)) > 1e-9)
    if motion.lateral_speed is not None:
        active |= np.abs(motion.lateral_speed(tc)) > 1e-9
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(np.int8), [0]])))
    return tuple((float(fine[max(a - 1, 0)]), float(tc[min(b, fine.size - 1)]))
                 for a, b in zip(edges[::2], edges[1::2]))


def truth_at(motion: Motion, stamp_ns: np.ndarray, motion_start_ns: int,
             initial_yaw: float = 0.0, grid_s: float = 2e-4) -> Truth:
    """
    Return the ground truth of ``motion`` at ``stamp_ns`` (any stamps, in any order).

    The motion is integrated with the trapezoid rule on a grid of ``grid_s`` s and
    interpolated linearly at the stamps; roll and pitch are evaluated at the stamps.

    :param motion_start_ns: UTC epoch ns at which the motion starts (before: at rest at the
        origin; after the end: at rest at the end pose).
    :param initial_yaw: heading at motion start, rad.
    """
    dt = min(grid_s, 1e-3)
    fine = np.arange(0.0, motion.duration + dt, dt)
    v = motion.speed(np.clip(fine, 0.0, motion.duration))
    w = motion.yaw_rate(np.clip(fine, 0.0, motion.duration))

    def cumtrapz(y: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)])

    yaw = initial_yaw + cumtrapz(w)
    if motion.lateral_speed is None:
        v_left = np.zeros_like(fine)
        x = cumtrapz(v * np.cos(yaw))
        y = cumtrapz(v * np.sin(yaw))
        d = cumtrapz(np.abs(v))
    else:  # the world velocity of the body velocity (v, v_left)
        v_left = motion.lateral_speed(np.clip(fine, 0.0, motion.duration))
        x = cumtrapz(v * np.cos(yaw) - v_left * np.sin(yaw))
        y = cumtrapz(v * np.sin(yaw) + v_left * np.cos(yaw))
        d = cumtrapz(np.hypot(v, v_left))
    t = (np.asarray(stamp_ns, dtype=np.int64) - motion_start_ns) * 1e-9
    tc = np.clip(t, 0.0, fine[-1])
    ta = np.clip(t, 0.0, motion.duration)
    moving = np.zeros(t.shape, dtype=bool)
    for t0, t1 in moving_intervals(motion):
        moving |= (t > t0) & (t < t1)
    return Truth(stamp_ns=np.asarray(stamp_ns, dtype=np.int64), x=np.interp(tc, fine, x),
                 y=np.interp(tc, fine, y), yaw=np.interp(tc, fine, yaw),
                 v=np.interp(tc, fine, v), d=np.interp(tc, fine, d),
                 v_left=np.interp(tc, fine, v_left),
                 roll=np.zeros_like(t) if motion.roll is None else motion.roll(ta),
                 pitch=np.zeros_like(t) if motion.pitch is None else motion.pitch(ta),
                 moving=moving)
