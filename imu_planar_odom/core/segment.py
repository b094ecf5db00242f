"""
The per-segment fit: the constant offset that a velocity at a stop reveals, and its drift.

Between two stops the velocity error of a constant offset error δ grows in a known way: along
the heading, δ·τ (Algorithm 1), or δ_b·Σ dt·e^{i·alpha} in odom (Algorithms 2 and 3, δ_b a
base_link planar offset). :class:`OffsetFit` accumulates those sensitivities sample by sample
while the segment is integrated; at the stop, :meth:`OffsetFit.offset` solves the velocity
found there for δ, and :meth:`OffsetFit.shift` gives the position error it caused at each
sample of the segment. The live pipeline (:mod:`imu_planar_odom.core.tracker`) corrects its
pose and Path with it; the offline zero-drift fit (:mod:`imu_planar_odom.core.zero_drift`)
fits each segment of a whole recording with it.
"""

from __future__ import annotations

from array import array
import math

#: Algorithms 2 and 3: a segment whose headings cancel (|Σ dt·e^{i·alpha}| below this share of
#: its duration, a turn-round) cannot tell a planar offset from its velocity.
MIN_STRAIGHTNESS = 0.2


class OffsetFit:
    """
    Sensitivities of one moving segment to its offset errors (mutable, one pipeline).

    Two errors of the levelled specific force (base_link, forward + i·left, m/s²): a constant
    offset δ, and a ramp that grows from 0 at the segment's start to m at its end (a tilt
    error that a gyro bias makes grow: ``tilt_tracking``).

    :param algorithm: 1, 2 or 3.
    :param keep: keep each sample's position sensitivities (for :meth:`shift`).
    """

    def __init__(self, algorithm: int, keep: bool = True) -> None:
        """Start an empty segment."""
        self.algorithm = algorithm
        self.keep = keep
        self.t = 0.0
        self.e = 0j
        self.et = 0j
        self.s = 0j
        self.st = 0j
        self._kept = (array('d'), array('d'), array('d'), array('d'))

    def __len__(self) -> int:
        """Return the number of samples kept."""
        return len(self._kept[0])

    def add(self, dt: float, yaw: float) -> None:
        """
        Add one integrated sample.

        :param dt: its time step, s.
        :param yaw: the heading after it, rad.
        """
        self.t += dt
        t = self.t
        if self.algorithm == 1:
            # Velocity errors along the heading: δ·τ and ramp slope·Σdt·τ.
            u = complex(math.cos(yaw), math.sin(yaw))
            self.e += dt
            self.et += dt * t
            self.s += dt * self.e * u
            self.st += dt * self.et * u
        else:
            # Velocity errors in odom: δ·Σdt·e^{i·alpha} and slope·Σdt·τ·e^{i·alpha}.
            u = complex(math.cos(yaw), math.sin(yaw))
            self.e += dt * u
            self.et += dt * t * u
            self.s += dt * self.e
            self.st += dt * self.et
        if self.keep:
            kept = self._kept
            kept[0].append(self.s.real)
            kept[1].append(self.s.imag)
            kept[2].append(self.st.real)
            kept[3].append(self.st.imag)

    def offset(self, v: float, v_left: float, yaw: float, ramp: complex = 0j
               ) -> complex | None:
        """
        Return the offset error δ that the velocity at the end reveals beside a known ramp.

        δ is in m/s², forward + i·left, base_link; None when the segment cannot tell it.

        :param v: velocity at the stop along base_link +x, m/s (the signed speed for 1).
        :param v_left: along base_link +y, m/s.
        :param yaw: heading at the stop, rad.
        :param ramp: the ramp's value at the end, m/s² (forward + i·left).
        """
        t = self.t
        if t <= 0.0:
            return None
        slope = ramp / t
        if self.algorithm == 1:
            return complex((v - slope.real * self.et.real) / t, 0.0)
        e = self.e
        if abs(e) < MIN_STRAIGHTNESS * t:
            return None
        vel = complex(v, v_left) * complex(math.cos(yaw), math.sin(yaw))
        return (vel - slope * self.et) / e

    def end_shift(self, delta: complex, ramp: complex = 0j) -> complex:
        """Return the position error (odom x + i·y, m) the errors caused by the segment's end."""
        return self._shift(self.s, self.st, delta, ramp)

    def shift(self, k: int, delta: complex, ramp: complex = 0j) -> complex:
        """Return the position error (odom x + i·y, m) caused up to kept sample ``k``."""
        kept = self._kept
        return self._shift(complex(kept[0][k], kept[1][k]), complex(kept[2][k], kept[3][k]),
                           delta, ramp)

    def _shift(self, s: complex, st: complex, delta: complex, ramp: complex) -> complex:
        """Return δ·s + slope·st (Algorithm 1: their forward parts)."""
        slope = ramp / self.t if self.t > 0.0 else 0j
        if self.algorithm == 1:
            return delta.real * s + slope.real * st
        return delta * s + slope * st
