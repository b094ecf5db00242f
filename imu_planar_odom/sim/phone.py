"""
A phone's inertial sensors reading a motion: the iPhone 4 error model of the paper's Table 1.

:func:`read_motion` samples a :class:`~.motion.Motion` with the accelerometer (LIS331DLH) and
the gyroscope (L3G4200D) of a :class:`PhoneModel`, each on a clock of its own, under a
:class:`Sampling`. The error model, applied in order, and the timing: docs/simulator.md,
*Error model* and *Timing*.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math

from imu_planar_odom.sim.attitude import ideal_accel, ideal_gyro
from imu_planar_odom.sim.motion import G, Motion
from imu_planar_odom.sim.perturb import Perturbation
import numpy as np

#: One milli-g, m/s².
MG = G * 1e-3


@dataclass(frozen=True)
class PhoneModel:
    """
    The sensor errors of an iPhone 4 (paper, Table 1), phone frame (x right, y top, z out).

    :param accel_bias: a_x, a_y, a_z bias, m/s² (Table 1: within ±20 mg).
    :param gyro_bias: w_x, w_y, w_z bias, rad/s (the paper measured 5e-3 rad/s on z).
    :param accel_noise: white noise per accelerometer axis, standard deviation, m/s² (the
        LIS331DLH's 218 µg/√Hz over a 25-50 Hz bandwidth: about 1.2 mg).
    :param gyro_noise: white noise per gyroscope axis, rad/s (iOS hands out a filtered rate,
        paper section 4: 2e-3 rad/s, below the raw L3G4200D's).
    :param accel_range: clipping limit, m/s² (±2 g).
    :param accel_digit: quantisation step, m/s² (1 mg/digit).
    :param gyro_range: clipping limit, rad/s (±2000 °/s).
    :param gyro_digit: quantisation step, rad/s (70 m°/s/digit).
    :param gyro_clock_offset_s: the gyroscope samples this long after the accelerometer, s.
    """

    accel_bias: tuple[float, float, float]
    gyro_bias: tuple[float, float, float]
    accel_noise: float = 0.012
    gyro_noise: float = 0.002
    accel_range: float = 2.0 * G
    accel_digit: float = MG
    gyro_range: float = math.radians(2000.0)
    gyro_digit: float = math.radians(0.070)
    gyro_clock_offset_s: float = 0.0044


@dataclass(frozen=True)
class Sampling:
    """
    When and how the phone samples.

    :param rate_hz: nominal sample rate of each sensor, Hz.
    :param rest_s: rest before the motion, s.
    :param rest_after_s: rest after the motion, s.
    :param tilt_shift_g: extra forward specific force from the motion start on, g.
    :param jitter: each sample time moved by up to ± this fraction of the period (< 0.5).
    :param drop: fraction of each sensor's samples removed at random (< 0.5).
    :param seed: seed of the generator (jitter, drops, noise).
    :param forward_axis: the phone axis that points forward (``+y`` in the paper).
    :param start_ns: UTC epoch ns at which the recording starts (the accelerometer's first
        sample comes half a period and 1 ms later).
    :param tilt_deg: peak tilt of each push, deg (each push draws 0.2 to 1 times it).
    :param settle_deg: each stop rests up to this away from the first rest tilt, deg.
    :param rest_tilt_deg: (roll, pitch) at rest before the first motion, deg.
    :param vibration_accel: vibration while moving, m/s² (RMS of the 0.1 s high-passed
        specific-force vector).
    :param vibration_gyro: vibration while moving, rad/s (the same of the angular rate).

    The last five override the scenario's :class:`~.perturb.Perturbation` when not None (the
    ``handpush`` scenario has tilt and vibration, the others none); their randomness comes
    from ``seed`` as well, from a generator of its own.
    """

    rate_hz: float = 100.0
    rest_s: float = 2.0
    rest_after_s: float = 2.0
    tilt_shift_g: float = 0.0
    jitter: float = 0.0
    drop: float = 0.0
    seed: int = 2026
    forward_axis: str = '+y'
    start_ns: int = 1_700_000_000_000_000_000
    tilt_deg: float | None = None
    settle_deg: float | None = None
    rest_tilt_deg: tuple[float, float] | None = None
    vibration_accel: float | None = None
    vibration_gyro: float | None = None

    @property
    def motion_start_ns(self) -> int:
        """UTC epoch ns at which the motion starts."""
        return self.start_ns + int(round(self.rest_s * 1e9))

    def perturbation(self, default: Perturbation) -> Perturbation:
        """Return ``default`` (a scenario's tilt and vibration) with this sampling's overrides."""
        names = {f.name for f in fields(Perturbation)}
        given = {f.name: getattr(self, f.name) for f in fields(self)
                 if f.name in names and getattr(self, f.name) is not None}
        return replace(default, **given)


@dataclass(frozen=True)
class PhoneStreams:
    """
    What the two sensors delivered, each on its own clock.

    :param accel_ns: (N,) int64 UTC epoch ns of the accelerometer samples.
    :param accel: (N, 3) specific force, m/s², phone frame (+g on z face-up).
    :param gyro_ns: (M,) int64 UTC epoch ns of the gyroscope samples.
    :param gyro: (M, 3) angular rate, rad/s, phone frame.
    """

    accel_ns: np.ndarray
    accel: np.ndarray
    gyro_ns: np.ndarray
    gyro: np.ndarray


#: Offset of the accelerometer's first sample after the recording start, s, besides half a
#: period (so that no jitter moves a sample before the start).
ACCEL_CLOCK_OFFSET_S = 0.001


def _sample_times(rng: np.random.Generator, sampling: Sampling, total_s: float,
                  offset_s: float, extra: int = 0) -> np.ndarray:
    """Return one sensor's sample stamps (UTC epoch ns), jittered and thinned."""
    period = 1.0 / sampling.rate_hz
    n = int(math.floor((total_s - offset_s) * sampling.rate_hz)) + 1 + extra
    t = offset_s + np.arange(n) * period
    t = t + rng.uniform(-sampling.jitter, sampling.jitter, n) * period
    keep = rng.random(n) >= sampling.drop
    keep[0] = keep[-1] = True
    return sampling.start_ns + np.round(t[keep] * 1e9).astype(np.int64)


def _digitise(values: np.ndarray, digit: float, limit: float) -> np.ndarray:
    """Return ``values`` clipped to ±``limit`` and rounded to a multiple of ``digit``."""
    return np.round(np.clip(values, -limit, limit) / digit) * digit


def read_motion(motion: Motion, model: PhoneModel, sampling: Sampling) -> PhoneStreams:
    """
    Return the accelerometer and gyroscope streams a phone records of ``motion``.

    The phone rests for ``sampling.rest_s`` s, moves, and rests ``rest_after_s`` s; see the
    docs/simulator.md for the error model. Deterministic for a given ``sampling.seed``. Tilt
    and vibration are the motion's (:func:`~.perturb.perturb`); this reads them.
    """
    if not 0.0 <= sampling.jitter < 0.5 or not 0.0 <= sampling.drop < 0.5:
        raise ValueError(f'jitter and drop must lie in [0, 0.5), got {sampling.jitter:g} and '
                         f'{sampling.drop:g}')
    rng = np.random.default_rng(sampling.seed)
    total_s = sampling.rest_s + motion.duration + sampling.rest_after_s
    # The accelerometer starts first and ends last, so that every gyroscope sample lies
    # inside its span and the merged recording keeps them all.
    offset = 0.5 / sampling.rate_hz + ACCEL_CLOCK_OFFSET_S
    accel_ns = _sample_times(rng, sampling, total_s, offset,
                             extra=int(math.ceil(model.gyro_clock_offset_s * sampling.rate_hz))
                             + 1)
    gyro_ns = _sample_times(rng, sampling, total_s, offset + model.gyro_clock_offset_s)

    def since_motion(stamp_ns: np.ndarray) -> np.ndarray:
        return (stamp_ns - sampling.motion_start_ns) * 1e-9

    accel = ideal_accel(motion, since_motion(accel_ns), sampling.forward_axis,
                        sampling.tilt_shift_g * G) + np.asarray(model.accel_bias)
    accel += rng.normal(0.0, model.accel_noise, accel.shape)
    gyro = ideal_gyro(motion, since_motion(gyro_ns)) + np.asarray(model.gyro_bias)
    gyro += rng.normal(0.0, model.gyro_noise, gyro.shape)
    return PhoneStreams(accel_ns=accel_ns,
                        accel=_digitise(accel, model.accel_digit, model.accel_range),
                        gyro_ns=gyro_ns,
                        gyro=_digitise(gyro, model.gyro_digit, model.gyro_range))
