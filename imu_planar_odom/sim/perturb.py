"""
Tilt and vibration on top of any planar motion, seeded: what a hand's push does to a phone.

:func:`perturb` returns a :class:`~.motion.Motion` whose phone tilts during each stretch of
motion (a push) and settles at a slightly different tilt at each stop, and vibrates while it
moves; the ground truth (:func:`~.motion.truth_at`) includes both. Every term is a closed-form
function of time, and each rate is the exact derivative of its angle or speed:

* tilt (roll, pitch in rad, :mod:`.attitude`): before the first push the rest tilt; during
  push k it moves from the tilt it rests at before to the one after (a quintic smoothstep;
  each stop's is the rest tilt plus a settle offset of its own) and bulges by a peak tilt
  ``b_k · sin²(π u)`` (u from 0 to 1 over the push), about the phone-plane axis across the
  push direction (± 30°, either way);
* vibration: six jitters per push, each a flat-topped window (0.05 s quintic tapers) times a
  sum of sines of 8-25 Hz: body displacements forward, left and up, whose second derivatives
  are the accelerations (so the velocity jitter is 0 outside the push and the displacement
  too), and roll, pitch and yaw angles, whose derivatives are the rates (the yaw jitter goes
  into the yaw rate, so the truth's yaw carries it; its net change over a push is 0).

The model: docs/simulator.md, *Tilt and vibration*.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

from imu_planar_odom.sim.motion import body_to_phone, Motion, moving_intervals, ProfileFn
import numpy as np

#: Each push's peak tilt is drawn from [this, 1] times ``Perturbation.tilt_deg``.
TILT_MIN_FRACTION = 0.2
#: Each stop's settle offset is drawn from [this, 1] times ``Perturbation.settle_deg``.
SETTLE_MIN_FRACTION = 0.3
#: The push tilt's axis is across the push direction within ± this, rad.
TILT_AXIS_SPREAD = math.radians(30.0)
#: Frequency band of the vibration, Hz (a 0.1 s high-pass passes it).
VIBRATION_BAND_HZ = (8.0, 25.0)
#: Sines per jitter (frequencies stratified over the band).
VIBRATION_SINES = 24
#: Taper at each end of a push's vibration window, s (at most a quarter of the push).
VIBRATION_TAPER_S = 0.05
#: Seed salt of the perturbation's generator (kept apart from the sensors' noise).
_SALT = 0x7117


@dataclass(frozen=True)
class Perturbation:
    """
    Tilt and vibration of a phone (all off by default).

    :param tilt_deg: peak tilt of each push, deg (each draws 0.2 to 1 times it).
    :param settle_deg: each stop rests at the first rest tilt plus an offset of up to this,
        deg (0.3 to 1 times it, in a random direction; the offsets do not add up).
    :param rest_tilt_deg: (roll, pitch) before the first push, deg.
    :param vibration_accel: vibration while moving, m/s²: the RMS of the norm of the 0.1 s
        high-passed specific force (split evenly over forward, left and up).
    :param vibration_gyro: vibration while moving, rad/s: the same of the angular rate (split
        evenly over roll, pitch and yaw).
    :param vibration_spread: each push's levels are drawn from (1 ± this) times the above.
    """

    tilt_deg: float = 0.0
    settle_deg: float = 0.0
    rest_tilt_deg: tuple[float, float] = (0.0, 0.0)
    vibration_accel: float = 0.0
    vibration_gyro: float = 0.0
    vibration_spread: float = 0.0

    @property
    def active(self) -> bool:
        """Whether it changes anything."""
        return bool(self.tilt_deg or self.settle_deg or any(self.rest_tilt_deg)
                    or self.vibration_accel or self.vibration_gyro)


def _smoothstep(u: np.ndarray, order: int) -> np.ndarray:
    """Return the quintic smoothstep S(u) = 10u³ - 15u⁴ + 6u⁵ (0 to 1) or its derivative."""
    u = np.clip(u, 0.0, 1.0)
    if order == 0:
        return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    if order == 1:
        return 30.0 * u * u * (1.0 - u) ** 2
    return 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)


@dataclass(frozen=True)
class _Push:
    """
    One push's tilt and vibration (times in s since the motion start, angles in rad).

    :param settle: (roll, pitch) change from the rest tilt before to the one after.
    :param bump: (roll, pitch) peak tilt at the middle of the push.
    :param freq: (6, K) Hz of each jitter's sines: forward, left, up, roll, pitch, yaw.
    :param phase: (6, K) rad.
    :param amp: (6, K) amplitude of each jitter's sines, m (displacements) or rad (angles).
    """

    t0: float
    t1: float
    settle: tuple[float, float]
    bump: tuple[float, float]
    freq: np.ndarray
    phase: np.ndarray
    amp: np.ndarray

    def window(self, t: np.ndarray, order: int) -> np.ndarray:
        """Return the flat-topped vibration window or its ``order``-th derivative at ``t``."""
        taper = min(VIBRATION_TAPER_S, 0.25 * (self.t1 - self.t0))
        a, b = (t - self.t0) / taper, (self.t1 - t) / taper
        sa, sb = _smoothstep(a, 0), _smoothstep(b, 0)
        if order == 0:
            return sa * sb
        da, db = _smoothstep(a, 1) / taper, -_smoothstep(b, 1) / taper
        if order == 1:
            return da * sb + sa * db
        return (_smoothstep(a, 2) * sb + sa * _smoothstep(b, 2)) / taper ** 2 + 2.0 * da * db

    def jitter(self, t: np.ndarray, axis: int, order: int) -> np.ndarray:
        """Return jitter ``axis`` (window times sines) or its ``order``-th derivative, t in s."""
        out = np.zeros_like(t)
        inside = (t > self.t0) & (t < self.t1)
        if not inside.any():
            return out
        ti = t[inside]
        omega = 2.0 * math.pi * self.freq[axis]
        arg = omega * (ti[:, None] - self.t0) + self.phase[axis]
        series = [(np.sin(arg) * self.amp[axis]).sum(axis=1)]
        if order >= 1:
            series.append((np.cos(arg) * (self.amp[axis] * omega)).sum(axis=1))
        if order >= 2:
            series.append(-(np.sin(arg) * (self.amp[axis] * omega ** 2)).sum(axis=1))
        binomial = ((1.0,), (1.0, 1.0), (1.0, 2.0, 1.0))[order]
        out[inside] = sum(c * self.window(ti, order - k) * series[k]
                          for k, c in enumerate(binomial))
        return out

    def tilt(self, t: np.ndarray, which: int, order: int) -> np.ndarray:
        """Return this push's settle change plus bump of roll (0) or pitch (1), or its rate."""
        span = self.t1 - self.t0
        u = (t - self.t0) / span
        inside = (u > 0.0) & (u < 1.0)
        if order == 0:
            bump = np.where(inside, np.sin(math.pi * u) ** 2, 0.0)
            return self.settle[which] * _smoothstep(u, 0) + self.bump[which] * bump
        bump = np.where(inside, math.pi * np.sin(2.0 * math.pi * u), 0.0)
        return (self.settle[which] * _smoothstep(u, 1) + self.bump[which] * bump) / span


def _push_axis(motion: Motion, t0: float, t1: float, forward_axis: str,
               fallback: float) -> tuple[float, float]:
    """Return the phone-plane unit vector (x, y) of the push direction (at its peak speed)."""
    t = np.linspace(t0, t1, 201)
    v = motion.speed(t)
    v_left = np.zeros_like(t) if motion.lateral_speed is None else motion.lateral_speed(t)
    k = int(np.argmax(np.hypot(v, v_left)))
    if math.hypot(v[k], v_left[k]) < 1e-9:  # a turn on the spot: any direction
        return math.cos(fallback), math.sin(fallback)
    dx, dy = body_to_phone(np.asarray(v[k]), np.asarray(v_left[k]), forward_axis)
    norm = math.hypot(float(dx), float(dy))
    return float(dx) / norm, float(dy) / norm


def _draw_pushes(motion: Motion, p: Perturbation, seed: int, forward_axis: str
                 ) -> tuple[_Push, ...]:
    """Return each push's tilt and vibration, drawn in a fixed order from ``seed``."""
    rng = np.random.default_rng([seed, _SALT])
    k_sines = VIBRATION_SINES
    lo, hi = VIBRATION_BAND_HZ
    pushes, offset = [], (0.0, 0.0)
    for t0, t1 in moving_intervals(motion):
        peak = math.radians(p.tilt_deg) * rng.uniform(TILT_MIN_FRACTION, 1.0)
        sign = 1.0 if rng.random() < 0.5 else -1.0
        spread = rng.uniform(-TILT_AXIS_SPREAD, TILT_AXIS_SPREAD)
        fallback = rng.uniform(0.0, 2.0 * math.pi)
        settle = math.radians(p.settle_deg) * rng.uniform(SETTLE_MIN_FRACTION, 1.0)
        settle_dir = rng.uniform(0.0, 2.0 * math.pi)
        factor = 1.0 + p.vibration_spread * rng.uniform(-1.0, 1.0)
        freq = lo + (np.arange(k_sines) + rng.random((6, k_sines))) * (hi - lo) / k_sines
        phase = rng.uniform(0.0, 2.0 * math.pi, (6, k_sines))
        dx, dy = _push_axis(motion, t0, t1, forward_axis, fallback)
        # The tilt's rotation axis lies across the push: (-dy, dx), turned by the spread.
        c, s = math.cos(spread), math.sin(spread)
        nx, ny = sign * (-dy * c - dx * s), sign * (-dy * s + dx * c)
        # Sines of equal rate (or acceleration) amplitude; each axis gets a third of the power.
        rate_amp = np.sqrt(2.0 / k_sines) * factor / math.sqrt(3.0) * np.asarray(
            [p.vibration_accel] * 3 + [p.vibration_gyro] * 3)[:, None]
        power = np.asarray([2, 2, 2, 1, 1, 1])[:, None]
        amp = rate_amp / (2.0 * math.pi * freq) ** power
        after = (settle * math.cos(settle_dir), settle * math.sin(settle_dir))
        pushes.append(_Push(t0, t1, (after[0] - offset[0], after[1] - offset[1]),
                            (peak * ny, peak * nx), freq, phase, amp))
        offset = after
    return tuple(pushes)


def perturb(motion: Motion, p: Perturbation, seed: int, forward_axis: str = '+y') -> Motion:
    """
    Return ``motion`` with the tilt and vibration of ``p`` (itself when ``p`` is all off).

    Each stretch of :func:`~.motion.moving_intervals` is a push. Deterministic for ``seed``;
    the draws of one push do not depend on the levels, so turning the vibration off keeps the
    tilt. The roll and pitch replace any the motion had; speeds and the yaw rate gain the
    jitters.

    :param forward_axis: the phone axis that points forward (the push's direction in the phone).
    """
    if not p.active:
        return motion
    pushes = _draw_pushes(motion, p, seed, forward_axis)
    rest = tuple(math.radians(a) for a in p.rest_tilt_deg)

    def jitter(axis: int, order: int) -> ProfileFn:
        return lambda t: sum((q.jitter(t, axis, order) for q in pushes), np.zeros_like(t))

    def tilt(which: int, order: int) -> ProfileFn:
        base = rest[which] if order == 0 else 0.0
        return lambda t: (sum((q.tilt(t, which, order) for q in pushes), np.zeros_like(t))
                          + base + jitter(3 + which, order)(t))

    changes = {'roll': tilt(0, 0), 'pitch': tilt(1, 0), 'roll_rate': tilt(0, 1),
               'pitch_rate': tilt(1, 1), 'intervals': moving_intervals(motion)}
    if p.vibration_accel:
        lateral_v = motion.lateral_speed or np.zeros_like
        lateral_a = motion.lateral_accel or np.zeros_like
        changes.update(
            speed=lambda t: motion.speed(t) + jitter(0, 1)(t),
            accel=lambda t: motion.accel(t) + jitter(0, 2)(t),
            lateral_speed=lambda t: lateral_v(t) + jitter(1, 1)(t),
            lateral_accel=lambda t: lateral_a(t) + jitter(1, 2)(t),
            vertical_accel=jitter(2, 2))
    if p.vibration_gyro:
        changes['yaw_rate'] = lambda t: motion.yaw_rate(t) + jitter(5, 1)(t)
    return replace(motion, **changes)


def highpass(stamp_ns: np.ndarray, values: np.ndarray, window_s: float = 0.1) -> np.ndarray:
    """
    Return ``values`` (N, m) less their mean over the samples within ± ``window_s``/2 s.

    :param stamp_ns: (N,) increasing int64 stamps, ns.
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    half = int(round(0.5 * window_s * 1e9))
    lo = np.searchsorted(t, t - half, side='left')
    hi = np.searchsorted(t, t + half, side='right')
    total = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)])
    return values - (total[hi] - total[lo]) / (hi - lo)[:, None]


def vibration_level(stamp_ns: np.ndarray, values: np.ndarray, where: np.ndarray,
                    window_s: float = 0.1) -> float:
    """
    Return the RMS of the norm of the ``window_s`` high-passed vectors at ``where``.

    :param values: (N, 3) accelerometer (m/s²) or gyroscope (rad/s) samples.
    :param where: (N,) bool, e.g. ``Truth.moving``.
    """
    hp = highpass(stamp_ns, values, window_s)
    return float(np.sqrt(np.mean(np.sum(hp[where] ** 2, axis=1))))
