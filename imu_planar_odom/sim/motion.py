"""
Synthetic planar motion and the IMU readings it produces, with ground truth.

A motion is a body speed v(t) (m/s, along base_link +x) and a yaw rate w(t) (rad/s about +z).
The phone lies face-up with ``forward_axis`` pointing forward; it reads specific force
``a_fwd = dv/dt`` forward, ``a_left = v·w`` (centripetal) leftwards, +g on z, and w on z, plus
constant biases and white noise from a seeded generator. Ground truth is integrated on a grid
``oversample`` times finer with the trapezoid rule, so it is exact to far below the
discretisation error of the algorithms.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.io.recording import ImuRecording
import numpy as np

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
    """

    name: str
    duration: float
    speed: ProfileFn
    accel: ProfileFn
    yaw_rate: ProfileFn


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

    odom is base_link at motion start; heading starts at ``initial_yaw``.
    """

    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    d: np.ndarray


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Return a raised-cosine step from 0 (t <= t0) to 1 (t >= t1)."""
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def _ramp_rate(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Return the time derivative of :func:`_ramp`, 1/s."""
    inside = (t > t0) & (t < t1)
    u = (t - t0) / (t1 - t0)
    return np.where(inside, 0.5 * np.pi * np.sin(np.pi * u) / (t1 - t0), 0.0)


def trapezoid_speed(v_max: float, t_ramp: float, t_cruise: float) -> tuple[ProfileFn, ProfileFn,
                                                                           float]:
    """
    Return (v(t), dv/dt, duration): smooth start to ``v_max`` (m/s), cruise, smooth stop.

    :param t_ramp: length of each ramp, s.
    :param t_cruise: time at ``v_max``, s.
    """
    t1, t2 = t_ramp, t_ramp + t_cruise
    t3 = t2 + t_ramp

    def speed(t: np.ndarray) -> np.ndarray:
        return v_max * (_ramp(t, 0.0, t1) - _ramp(t, t2, t3))

    def accel(t: np.ndarray) -> np.ndarray:
        return v_max * (_ramp_rate(t, 0.0, t1) - _ramp_rate(t, t2, t3))

    return speed, accel, t3


def straight(v_max: float = 0.5, t_ramp: float = 1.0, t_cruise: float = 3.0) -> Motion:
    """Return a straight run along the forward axis: start, cruise at ``v_max`` m/s, stop."""
    speed, accel, dur = trapezoid_speed(v_max, t_ramp, t_cruise)
    return Motion('straight', dur, speed, accel, lambda t: np.zeros_like(t))


def circle(radius: float = 0.22, v_max: float = 1.0, turns: float = 10.0, t_ramp: float = 1.0,
           left: bool = True) -> Motion:
    """
    Return a circle of ``radius`` m (the paper's wheel: 0.22 m, ten turns), yaw rate v/R.

    :param turns: full turns at cruise speed ``v_max`` (m/s), besides the ramps.
    :param left: counter-clockwise seen from above (w_z > 0) when true.
    """
    t_cruise = turns * 2.0 * math.pi * radius / v_max
    speed, accel, dur = trapezoid_speed(v_max, t_ramp, t_cruise)
    sign = 1.0 if left else -1.0
    return Motion('circle', dur, speed, accel, lambda t: sign * speed(t) / radius)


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
    speed, accel, dur = trapezoid_speed(v_max, t_ramp, t_cruise)

    def yaw_rate(t: np.ndarray) -> np.ndarray:
        w = np.zeros_like(t)
        for t0 in starts:
            w += (math.pi / 2.0) * _ramp_rate(t, t0, t0 + corner_s)
        return w

    return Motion('loop', dur, speed, accel, yaw_rate)


def simulate(motion: Motion, rate_hz: float = 100.0, rest_s: float = 2.0,
             rest_after_s: float = 1.0, errors: SensorErrors | None = None,
             forward_axis: str = '+y', initial_yaw: float = 0.0, seed: int = 0,
             start_ns: int = 1_700_000_000_000_000_000, oversample: int = 50
             ) -> tuple[ImuRecording, Truth]:
    """
    Return the phone recording of ``motion`` after ``rest_s`` s at rest, and its ground truth.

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
    tm = np.clip(t, 0.0, motion.duration)
    moving = (t > 0.0) & (t < motion.duration)
    v = np.where(moving, motion.speed(tm), 0.0)
    a_fwd = np.where(moving, motion.accel(tm), 0.0)
    w = np.where(moving, motion.yaw_rate(tm), 0.0)
    a_left = v * w
    # Body (fwd, left) to phone (x, y): invert the axis map (its matrix is orthonormal).
    m = axis_map(forward_axis)
    ax = m.fx * a_fwd + m.lx * a_left
    ay = m.fy * a_fwd + m.ly * a_left
    rng = np.random.default_rng(seed)
    accel = np.stack([ax, ay, np.full(n, G)], axis=1) + np.asarray(err.accel_bias)
    gyro = np.stack([np.zeros(n), np.zeros(n), w], axis=1) + np.asarray(err.gyro_bias)
    accel += rng.normal(0.0, err.accel_noise, (n, 3)) if err.accel_noise > 0 else 0.0
    gyro += rng.normal(0.0, err.gyro_noise, (n, 3)) if err.gyro_noise > 0 else 0.0
    rec = ImuRecording(stamp_ns=stamp_ns, accel=accel, gyro=gyro, source_format='simulated',
                       time_base=f'simulated {rate_hz:g} Hz clock', sources=(motion.name,))
    return rec, _truth(motion, stamp_ns, t, initial_yaw, oversample)


def _truth(motion: Motion, stamp_ns: np.ndarray, t: np.ndarray, initial_yaw: float,
           oversample: int) -> Truth:
    """Integrate the motion on a fine grid and sample it at the stamps."""
    dt = (t[1] - t[0]) / oversample if t.shape[0] > 1 else 1e-3
    fine = np.arange(0.0, motion.duration + dt, dt)
    v = motion.speed(np.clip(fine, 0.0, motion.duration))
    w = motion.yaw_rate(np.clip(fine, 0.0, motion.duration))

    def cumtrapz(y: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)])

    yaw = initial_yaw + cumtrapz(w)
    x = cumtrapz(v * np.cos(yaw))
    y = cumtrapz(v * np.sin(yaw))
    d = cumtrapz(np.abs(v))
    tc = np.clip(t, 0.0, fine[-1])
    return Truth(stamp_ns=stamp_ns, x=np.interp(tc, fine, x), y=np.interp(tc, fine, y),
                 yaw=np.interp(tc, fine, yaw), v=np.interp(tc, fine, v),
                 d=np.interp(tc, fine, d))
