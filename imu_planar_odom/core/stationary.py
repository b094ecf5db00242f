"""
Stationary detection and zero-velocity updates (ZUPT): beyond the paper.

:class:`StationaryDetector` is the IMU part of the stop test: the SHOE statistic (the
generalised likelihood ratio test of Skog et al.) over a sliding window of ``zupt_window`` s,
turned into the log-likelihood ratio of "still" against "moving". The pipeline
(:class:`~imu_planar_odom.core.tracker.PlanarTracker`) adds the prior odds from its velocity
estimate and the time since the last stop (the Bayesian adaptive threshold of Wahlström,
Skog et al.), zeroes the velocity, and refines the biases, each a scalar Kalman estimate
(:class:`BiasEstimate`), from the velocity at the stop and the stop's means
(:class:`StillAverage`). The rules: docs/drift_control.md, *Stops: zero-velocity updates*.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
import math

from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.core.config import TrackerConfig

#: Growth of each accelerometer bias variance per second of time, (m/s²)²/s: a bias drift
#: of about 0.2 mg per √s.
BIAS_RANDOM_WALK = 4e-8
#: Growth of each gyro bias variance per second, (rad/s)²/s.
GYRO_RANDOM_WALK = 1e-10
#: A measurement this many standard deviations from the estimate replaces it.
CHANGE_SIGMAS = 4.0
#: A stop ends at the first sample whose horizontal specific force is further than this
#: many standard deviations of the rest noise from the window mean (or :data:`SPIKE_FLOOR`).
SPIKE_SIGMAS = 5.0
#: The smallest specific force, m/s², that ends a stop on its own.
SPIKE_FLOOR = 0.04
#: A still window holds at least this many samples.
MIN_WINDOW_SAMPLES = 5
#: The statistic's noise levels are at least these (m/s², rad/s): a quantised or filtered
#: phone can report a rest noise far below what it shows once it has been moved.
ACCEL_NOISE_FLOOR = 0.005
GYRO_NOISE_FLOOR = 5e-4
#: Spread of the bias-corrected horizontal mean specific force of a still window, m/s²: a
#: phone put down at a slightly different tilt (a few mg) still reads as still, while a
#: steady push or a slow ramp (its mean, not its spread) reads as motion.
STILL_OFFSET_STD = 0.03
#: Prior probability that a moving phone reads exactly like a still one over a window (a
#: cruise without vibration). It caps the evidence one window gives for a stop at
#: -ln(SMOOTH_MOTION) (about 4.6), so that the velocity estimate and the time since the last
#: stop decide the ambiguous cases, and a long still interval wins by accumulating windows.
SMOOTH_MOTION = 0.01


class StationaryDetector:
    """
    Sliding-window SHOE stillness statistic and its likelihood ratio (constant cost per sample).

    The window holds the fewest latest samples spanning ``zupt_window`` s (at least
    :data:`MIN_WINDOW_SAMPLES`). Over its N samples, with ā its mean specific force, b the
    gyro biases and g the rest window's gravity, the accelerometer and gyro parts of the
    statistic are ``S_a = Σ ‖a_k − g·ā/‖ā‖‖² / σ_a²`` and ``S_w = Σ ‖ω_k − b‖² / σ_w²``, from
    running sums. Still, each is chi-square (3N − 2 and 3N degrees of freedom); moving, its
    scale grows by ``λ = 1 + s²/σ²`` with s the motion's vibration (``zupt_motion_accel``,
    ``zupt_motion_gyro``). The window's bias-corrected horizontal mean m adds its own ratio:
    N(0, σ_a²/N + :data:`STILL_OFFSET_STD`²) still against that plus ``zupt_motion_accel``²
    moving (SHOE cannot see a constant acceleration: the mean's direction absorbs it).
    :meth:`add` returns the log of the likelihood ratio, the SHOE part capped by
    :data:`SMOOTH_MOTION`: docs/drift_control.md, *Stops: zero-velocity updates*.
    """

    def __init__(self, cfg: TrackerConfig, gravity: float, accel_std: float,
                 gyro_std: float, accel_shift: tuple[float, float, float]) -> None:
        """
        Create an empty detector.

        :param gravity: |g| measured at rest, m/s².
        :param accel_std: per-sample accelerometer noise σ_a at rest, m/s² (per axis, RMS).
        :param gyro_std: per-sample gyro noise σ_w at rest, rad/s (per axis, RMS).
        :param accel_shift: a specific force near the samples', m/s², phone frame (the rest
            mean): the running sums hold the samples minus it.
        """
        self._span_ns = int(round(cfg.zupt_window * 1e9))
        self._g = gravity
        sa = max(accel_std, ACCEL_NOISE_FLOOR)
        sw = max(gyro_std, GYRO_NOISE_FLOOR)
        self._ia = 1.0 / (sa * sa)
        self._iw = 1.0 / (sw * sw)
        lam_a = 1.0 + (cfg.zupt_motion_accel / sa) ** 2
        lam_w = 1.0 + (cfg.zupt_motion_gyro / sw) ** 2
        # log LR = Σ_p (k_p/2)·ln λ_p - (S_p/2)·(1 - 1/λ_p), k_a = 3N - 2, k_w = 3N.
        self._ln_a, self._ln_w = 0.5 * math.log(lam_a), 0.5 * math.log(lam_w)
        self._ka, self._kw = 0.5 * (1.0 - 1.0 / lam_a), 0.5 * (1.0 - 1.0 / lam_w)
        self._cap = -math.log(SMOOTH_MOTION)
        self._sa_var = sa * sa
        self._motion_var = cfg.zupt_motion_accel ** 2
        self._c = accel_shift
        self._bias = (0.0, 0.0, 0.0)
        self.reset()

    def set_gyro_bias(self, bx: float, by: float, bz: float) -> None:
        """Use these gyro biases, rad/s, phone frame, from the next sample on."""
        self._bias = (bx, by, bz)

    def reset(self) -> None:
        """Forget every sample (after a gap, a stop or a recalibration)."""
        self._win: deque[tuple[int, float, float, float, float, float, float]] = deque()
        self._sa = [0.0, 0.0, 0.0]
        self._sa2 = 0.0
        self._sw = [0.0, 0.0, 0.0]
        self._sw2 = 0.0
        self._body = [0.0, 0.0]
        self._d2 = 0.0
        self._prev: tuple[float, float, float] | None = None
        #: The last full window's SHOE part favours rest (its spread and rates are still's,
        #: whatever its mean).
        self.quiet = False

    @property
    def accel_var(self) -> float:
        """Return σ_a², (m/s²)²: the rest noise the statistic uses (floored)."""
        return self._sa_var

    def __len__(self) -> int:
        """Return the number of samples in the window."""
        return len(self._win)

    @property
    def samples(self) -> list[tuple[int, float, float, float, float, float, float]]:
        """Return the window's samples, oldest first: (stamp ns, a_x, a_y, a_z, w_x, w_y, w_z)."""
        return [w[:7] for w in self._win]

    def add(self, stamp_ns: int, ax: float, ay: float, az: float, wx: float, wy: float,
            wz: float, a_fwd: float, a_left: float) -> float | None:
        """
        Add one sample; return the log-likelihood ratio still/moving of the window ending at it.

        :param ax: a_x as measured, m/s², phone frame (likewise ``ay``, ``az``).
        :param wx: w_x as measured, rad/s (likewise ``wy``, ``wz``).
        :param a_fwd: the bias-corrected (levelled) forward specific force, m/s², base_link
            (likewise ``a_left``).
        :returns: the log-likelihood ratio (positive: still is the likelier), or None while
            the window does not yet span ``zupt_window``.
        """
        prev = self._prev
        d2 = 0.0
        if prev is not None:
            d2 = (ax - prev[0]) ** 2 + (ay - prev[1]) ** 2 + (az - prev[2]) ** 2
        self._prev = (ax, ay, az)
        c = self._c
        dx, dy, dz = ax - c[0], ay - c[1], az - c[2]
        qa = dx * dx + dy * dy + dz * dz
        qw = wx * wx + wy * wy + wz * wz
        win = self._win
        win.append((stamp_ns, ax, ay, az, wx, wy, wz, a_fwd, a_left, d2, dx, dy, dz, qa, qw))
        sa, sw, body = self._sa, self._sw, self._body
        # Unrolled: the same operations as a loop over the sums, in the same order.
        sa[0] += dx
        sa[1] += dy
        sa[2] += dz
        sw[0] += wx
        sw[1] += wy
        sw[2] += wz
        body[0] += a_fwd
        body[1] += a_left
        self._sa2 += qa
        self._sw2 += qw
        self._d2 += d2
        span = self._span_ns
        while len(win) > MIN_WINDOW_SAMPLES and stamp_ns - win[1][0] >= span:
            old = win.popleft()
            sa[0] -= old[10]
            sa[1] -= old[11]
            sa[2] -= old[12]
            sw[0] -= old[4]
            sw[1] -= old[5]
            sw[2] -= old[6]
            body[0] -= old[7]
            body[1] -= old[8]
            self._sa2 -= old[13]
            self._sw2 -= old[14]
            self._d2 -= old[9]
        n = len(win)
        if n < MIN_WINDOW_SAMPLES or stamp_ns - win[0][0] < span:
            return None
        s_a, s_w = self.statistic()
        llr = (n * (3.0 * self._ln_a + 3.0 * self._ln_w) - 2.0 * self._ln_a
               - self._ka * s_a - self._kw * s_w)
        self.quiet = llr > 0.0
        # The mean: 2-D normal, variance v0 still and v0 + s² moving.
        v0 = self._sa_var / n + STILL_OFFSET_STD * STILL_OFFSET_STD
        v1 = v0 + self._motion_var
        mf, ml = self._body[0] / n, self._body[1] / n
        mean = math.log(v1 / v0) - 0.5 * (mf * mf + ml * ml) * (1.0 / v0 - 1.0 / v1)
        return min(llr, self._cap) + mean

    def body_mean(self) -> tuple[float, float]:
        """Return the window's mean bias-corrected forward and leftward specific force, m/s²."""
        n = max(len(self._win), 1)
        return self._body[0] / n, self._body[1] / n

    def shake(self) -> float:
        """
        Return the window's vibration over the rest noise: Σ‖a_k − a_(k-1)‖² / (6·N·σ_a²).

        1 for white noise at rest; first differences leave out smooth changes of the
        acceleration (a curve, a ramp), so only shaking raises it.
        """
        n = len(self._win)
        return self._d2 * self._ia / (6.0 * n) if n >= MIN_WINDOW_SAMPLES else 0.0

    def statistic(self) -> tuple[float, float]:
        """Return (S_a, S_w) of the current window: the SHOE sums, dimensionless."""
        n = len(self._win)
        c, sa = self._c, self._sa
        # Σ‖a − g·ā/‖ā‖‖² = Σ‖a‖² − 2g‖Σa‖ + N g², with a = c + d (d the shifted samples).
        mx, my, mz = sa[0] + n * c[0], sa[1] + n * c[1], sa[2] + n * c[2]
        norm2 = self._sa2 + 2.0 * (c[0] * sa[0] + c[1] * sa[1] + c[2] * sa[2]) + n * (
            c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        g = self._g
        s_a = max(norm2 - 2.0 * g * math.sqrt(mx * mx + my * my + mz * mz) + n * g * g, 0.0)
        b, sw = self._bias, self._sw
        s_w = max(self._sw2 - 2.0 * (b[0] * sw[0] + b[1] * sw[1] + b[2] * sw[2])
                  + n * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]), 0.0)
        return s_a * self._ia, s_w * self._iw


def make_detector(cfg: TrackerConfig, bias: RestBias) -> StationaryDetector:
    """Return the stillness detector for the noise and gravity of ``bias`` (its gyro biases)."""
    sa = math.sqrt(sum(v * v for v in bias.accel_std) / 3.0)
    sw = math.sqrt(sum(v * v for v in bias.gyro_std) / 3.0)
    detector = StationaryDetector(cfg, bias.gravity, sa, sw,
                                  bias.accel_mean)
    detector.set_gyro_bias(bias.w_x, bias.w_y, bias.w_z)
    return detector


def aged(bias: RestBias, stamp_ns: int) -> RestBias:
    """
    Return known biases as of ``stamp_ns``: their variances grown by the bias random walk.

    A bias file from a week ago is less certain than when it was written (the biases drift);
    the growth is that of the zero-velocity updates' estimates
    (:data:`BIAS_RANDOM_WALK` and :data:`GYRO_RANDOM_WALK` per second).
    """
    age_s = max(stamp_ns - bias.end_ns, 0) * 1e-9
    return replace(bias, start_ns=stamp_ns, end_ns=stamp_ns,
                   a_fwd_se=math.sqrt(bias.a_fwd_se ** 2 + BIAS_RANDOM_WALK * age_s),
                   a_left_se=math.sqrt(bias.a_left_se ** 2 + BIAS_RANDOM_WALK * age_s),
                   w_z_se=math.sqrt(bias.w_z_se ** 2 + GYRO_RANDOM_WALK * age_s),
                   w_x_se=math.sqrt(bias.w_x_se ** 2 + GYRO_RANDOM_WALK * age_s),
                   w_y_se=math.sqrt(bias.w_y_se ** 2 + GYRO_RANDOM_WALK * age_s))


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


class StillAverage:
    """Running means of a stop's samples: a_x, a_y, a_z (m/s²), w_x, w_y, w_z (rad/s)."""

    def __init__(self) -> None:
        """Start empty."""
        self.n = 0
        self.sums = [0.0] * 6
        self.first_ns = 0

    def add(self, sample: tuple[int, float, float, float, float, float, float],
            sign: int = 1) -> None:
        """Add one stationary sample (``sign`` -1: take back one added before)."""
        if self.n == 0:
            self.first_ns = sample[0]
        self.n += sign
        s = self.sums
        for k in range(6):
            s[k] += sign * sample[k + 1]

    def means(self) -> tuple[float, ...]:
        """Return the mean a_x, a_y, a_z (m/s²) and w_x, w_y, w_z (rad/s)."""
        n = max(self.n, 1)
        return tuple(v / n for v in self.sums)
