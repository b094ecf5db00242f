"""
The long-run motion of the soak: drive around, stop once a minute, for as long as asked.

Each minute: :data:`DRIVE_S` of driving (speed up to :data:`SPEED` m/s along the phone's +y,
turning at a slowly varying rate, then slowing down), and the rest of the minute standing
still. The IMU readings follow from the motion exactly (forward acceleration on y, centripetal
on -x, gravity on z), plus fixed biases and white noise from a seeded generator. Samples are
made in chunks, so an hour at 100 Hz never sits in memory at once. The soak harness
(:mod:`soak_harness`) and the one-hour data of the benchmarks (:mod:`hour_data`) use it.
"""

from __future__ import annotations

from collections.abc import Iterator
import math

import numpy as np

#: Driving per minute, s (the rest of the minute is a stop).
DRIVE_S = 45.0
#: Cruise speed, m/s.
SPEED = 0.3
#: Ramp time to and from the cruise speed, s (0.3 m/s²: well above what the stop test's
#: window mean accepts as rest; see docs/drift_control.md).
RAMP_S = 1.0
#: Rest before the first minute (the calibration window), s.
LEAD_S = 3.0
#: Accelerometer and gyroscope white noise (std per sample): m/s², rad/s.
ACCEL_NOISE, GYRO_NOISE = 0.01, 0.002
#: Fixed biases: phone x, y, z in m/s²; gyroscope z in rad/s.
ACCEL_BIAS, GYRO_BIAS = (0.02, -0.015, 0.05), 0.003


def _speed_and_accel(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return speed (m/s) and forward acceleration (m/s²) at ``t`` s into a minute."""
    ramp = SPEED / RAMP_S
    v = np.clip(np.minimum(t, DRIVE_S - t) * ramp, 0.0, SPEED)
    up = (t > 0) & (t < RAMP_S)
    down = (t > DRIVE_S - RAMP_S) & (t < DRIVE_S)
    a = np.where(up, ramp, 0.0) - np.where(down, ramp, 0.0)
    return v, a


def soak_chunks(minutes: float, rate_hz: float = 100.0, chunk: int = 10_000, seed: int = 1,
                start_ns: int = 1_700_000_000_000_000_000) -> Iterator[
                    tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """
    Yield ``(stamp_ns, accel, gyro)`` chunks of the soak motion (phone frame, face-up).

    :param minutes: length after the lead-in rest, min.
    :param rate_hz: sample rate, Hz.
    :param chunk: samples per chunk.
    :returns: int64 (K,) stamps, ns; (K, 3) specific force, m/s²; (K, 3) rate, rad/s.
    """
    rng = np.random.default_rng(seed)
    n = int(round((LEAD_S + minutes * 60.0) * rate_hz))
    for lo in range(0, n, chunk):
        k = np.arange(lo, min(lo + chunk, n), dtype=np.int64)
        t = k / rate_hz - LEAD_S
        in_minute = np.mod(t, 60.0)
        driving = t >= 0.0
        v, a = _speed_and_accel(in_minute)
        v, a = np.where(driving, v, 0.0), np.where(driving, a, 0.0)
        # A turn rate that wanders with the minute, zero when standing.
        w = np.where(v > 0, 0.4 * np.sin(2 * math.pi * t / 37.0) * (v / SPEED), 0.0)
        accel = np.column_stack([-v * w, a, np.full(k.shape, 9.80665)])
        accel += np.asarray(ACCEL_BIAS) + rng.normal(0.0, ACCEL_NOISE, accel.shape)
        gyro = np.column_stack([np.zeros(k.shape), np.zeros(k.shape), w + GYRO_BIAS])
        gyro += rng.normal(0.0, GYRO_NOISE, gyro.shape)
        stamp = start_ns + np.round(k * (1e9 / rate_hz)).astype(np.int64)
        yield stamp, accel, gyro
