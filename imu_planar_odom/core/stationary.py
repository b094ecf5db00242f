"""
Stationary detection and zero-velocity updates (ZUPT): beyond the paper.

:class:`StationaryDetector` is the IMU part of the stop test (a still sliding window of
``zupt_window`` s); the pipeline (:class:`~imu_planar_odom.core.tracker.PlanarTracker`) adds
the speed gate, zeroes the velocity, and refines the biases, each a scalar Kalman estimate
(:class:`BiasEstimate`), from the velocity at the stop and the stop's means
(:class:`StillAverage`). The rules: docs/drift_control.md, *Stops: zero-velocity updates*.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

from imu_planar_odom.core.config import TrackerConfig

#: Growth of each accelerometer bias variance per second of time, (m/s²)²/s: a bias drift
#: of about 0.2 mg per √s.
BIAS_RANDOM_WALK = 4e-8
#: Growth of the gyro bias variance per second, (rad/s)²/s.
GYRO_RANDOM_WALK = 1e-10
#: A measurement this many standard deviations from the estimate replaces it.
CHANGE_SIGMAS = 4.0
#: A stop ends at the first sample whose bias-corrected horizontal specific force exceeds this
#: many standard deviations of the rest window's noise (or ``zupt_accel_std_max``, if larger).
SPIKE_SIGMAS = 5.0
#: A still window holds at least this many samples.
MIN_WINDOW_SAMPLES = 5
#: A still window's bias-corrected forward and leftward means are at most this many
#: ``zupt_accel_std_max``: a steady push reads as low variance but not as zero mean, while a
#: phone put down at a slightly different tilt (an offset of a few mg) still reads as still.
MEAN_FACTOR = 3.0


class StationaryDetector:
    """
    Sliding-window IMU stillness test (constant cost per sample).

    The window holds the fewest latest samples spanning ``zupt_window`` s (at least
    :data:`MIN_WINDOW_SAMPLES`); its tests, on the accelerometer's spread, the bias-corrected
    means (:data:`MEAN_FACTOR`) and the yaw rate: docs/drift_control.md, *Stops:
    zero-velocity updates*.
    """

    def __init__(self, cfg: TrackerConfig) -> None:
        """Create an empty detector for ``cfg``."""
        self._span_ns = int(round(cfg.zupt_window * 1e9))
        self._var_max = cfg.zupt_accel_std_max ** 2
        self._mean_max = MEAN_FACTOR * cfg.zupt_accel_std_max
        self._gyro_max = cfg.zupt_gyro_max
        self.reset()

    def reset(self) -> None:
        """Forget every sample (after a gap or a recalibration)."""
        self._win: deque[tuple[int, float, float, float, float, float, float, bool]] = deque()
        self._shift: tuple[float, float, float] | None = None
        self._s1 = [0.0, 0.0, 0.0]
        self._s2 = [0.0, 0.0, 0.0]
        self._body = [0.0, 0.0]
        self._turning = 0
        #: (forward, leftward) mean, m/s², of a window that is quiet and not turning but whose
        #: bias-corrected mean is too far from zero; else None (set by :meth:`add`).
        self.offset: tuple[float, float] | None = None

    @property
    def first_ns(self) -> int:
        """Return the stamp of the window's oldest sample, ns."""
        return self._win[0][0]

    @property
    def samples(self) -> list[tuple[int, float, float, float, float, float, float, bool]]:
        """
        Return the window's samples, oldest first.

        Each is (stamp ns, a_x, a_y, a_z m/s² and w_z rad/s as measured, a_fwd and a_left
        bias-corrected m/s², turning).
        """
        return list(self._win)

    def add(self, stamp_ns: int, ax: float, ay: float, az: float, wz: float,
            a_fwd: float, a_left: float, wz_corrected: float) -> bool | None:
        """
        Add one sample; return whether the window ending at it is still.

        :param stamp_ns: its stamp, ns.
        :param ax: a_x as measured, m/s², phone frame (likewise ``ay``, ``az``).
        :param wz: w_z as measured, rad/s about +z.
        :param a_fwd: bias-corrected forward specific force, m/s² (base_link; likewise
            ``a_left``).
        :param wz_corrected: bias-corrected w_z, rad/s.

        :returns: True when the window ending at this sample is still, False when it is not,
            None while it does not yet span ``zupt_window`` (after a reset) and no sample in
            it turns.
        """
        sh = self._shift
        if sh is None:
            sh = self._shift = (ax, ay, az)
        s1, s2 = self._s1, self._s2
        turning = abs(wz_corrected) > self._gyro_max
        # Per axis, unrolled (the same operations in the same order as a loop over k).
        d = ax - sh[0]
        s1[0] += d
        s2[0] += d * d
        d = ay - sh[1]
        s1[1] += d
        s2[1] += d * d
        d = az - sh[2]
        s1[2] += d
        s2[2] += d * d
        body = self._body
        body[0] += a_fwd
        body[1] += a_left
        win = self._win
        win.append((stamp_ns, ax, ay, az, wz, a_fwd, a_left, turning))
        self._turning += turning
        span = self._span_ns
        while len(win) > MIN_WINDOW_SAMPLES and stamp_ns - win[1][0] >= span:
            old = win.popleft()
            self._turning -= old[7]
            body[0] -= old[5]
            body[1] -= old[6]
            d = old[1] - sh[0]
            s1[0] -= d
            s2[0] -= d * d
            d = old[2] - sh[1]
            s1[1] -= d
            s2[1] -= d * d
            d = old[3] - sh[2]
            s1[2] -= d
            s2[2] -= d * d
        n = len(win)
        self.offset = None
        if self._turning:
            return False
        full = n >= MIN_WINDOW_SAMPLES and stamp_ns - win[0][0] >= span
        if abs(body[0]) > self._mean_max * n or abs(body[1]) > self._mean_max * n:
            if full and self._quiet(n):
                self.offset = (body[0] / n, body[1] / n)
            return False
        if not full:
            return None
        return self._quiet(n)

    def _quiet(self, n: int) -> bool:
        """Return True when every accelerometer axis of the window is within the std limit."""
        s1, s2 = self._s1, self._s2
        top = self._var_max
        return ((s2[0] - s1[0] * s1[0] / n) / (n - 1) <= top
                and (s2[1] - s1[1] * s1[1] / n) / (n - 1) <= top
                and (s2[2] - s1[2] * s1[2] / n) / (n - 1) <= top)


@dataclass
class BiasEstimate:
    """
    One bias as a scalar Kalman estimate (mutable, owned by one pipeline).

    :param value: the bias, m/s² or rad/s.
    :param var: its variance, (m/s²)² or (rad/s)².
    :param random_walk: growth of :attr:`var` per second.
    :param stamp_ns: time of the last update, ns.
    """

    value: float
    var: float
    random_walk: float
    stamp_ns: int

    def update(self, z: float, r: float, stamp_ns: int) -> float:
        """
        Fold in a measurement ``z`` of variance ``r`` taken at ``stamp_ns``; return the change.

        A measurement more than :data:`CHANGE_SIGMAS` standard deviations away replaces the
        estimate (the offset changed).
        """
        if not (math.isfinite(z) and math.isfinite(r)) or r <= 0.0:
            return 0.0
        p = self.var + self.random_walk * max(stamp_ns - self.stamp_ns, 0) * 1e-9
        if (z - self.value) ** 2 > CHANGE_SIGMAS ** 2 * (p + r):
            p = 1e6 * r
        gain = p / (p + r)
        change = gain * (z - self.value)
        self.value += change
        self.var = (1.0 - gain) * p
        self.stamp_ns = stamp_ns
        return change


@dataclass
class StillAverage:
    """Running means of a stop's samples: a_x, a_y, a_z (m/s²) and w_z (rad/s), phone frame."""

    n: int = 0
    sx: float = 0.0
    sy: float = 0.0
    sz: float = 0.0
    sw: float = 0.0
    first_ns: int = 0
    last_ns: int = 0

    def add(self, stamp_ns: int, ax: float, ay: float, az: float, wz: float) -> None:
        """Add one stationary sample."""
        self._add(stamp_ns, ax, ay, az, wz, 1)

    def remove(self, ax: float, ay: float, az: float, wz: float) -> None:
        """Take back a sample added before (it was the onset of motion, not a stop)."""
        self._add(self.last_ns, ax, ay, az, wz, -1)

    def _add(self, stamp_ns: int, ax: float, ay: float, az: float, wz: float,
             sign: int) -> None:
        """Add (``sign`` 1) or remove (-1) one sample."""
        if self.n == 0:
            self.first_ns = stamp_ns
        self.n += sign
        self.sx += sign * ax
        self.sy += sign * ay
        self.sz += sign * az
        self.sw += sign * wz
        self.last_ns = stamp_ns

    def means(self) -> tuple[float, float, float, float]:
        """Return the mean a_x, a_y, a_z (m/s²) and w_z (rad/s)."""
        n = max(self.n, 1)
        return self.sx / n, self.sy / n, self.sz / n, self.sw / n
