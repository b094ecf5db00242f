"""
A phone pushed about a table by hand: pushes, stops, sideways legs and an out-and-back.

The phone never turns: each leg moves it along its forward axis (the speed v) or sideways
along its own x axis (the lateral speed v_left = -v_x for the paper's forward axis +y), as
raised-cosine steps (:class:`~.motion.SpeedProfile`). A push is a bell: a rise to a peak
speed and a fall back to rest, of peak acceleration ``v_peak·π/(2·rise)``; the out-and-back
goes out, reverses without stopping and comes back to where it started. :data:`HANDPUSH_LEGS`
is the layout; the scenario adds the tilt and vibration of :data:`HANDPUSH_PERTURBATION`
(docs/simulator.md, *Scenarios* and *Tilt and vibration*).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from imu_planar_odom.sim.motion import Motion, SpeedProfile
from imu_planar_odom.sim.perturb import Perturbation
import numpy as np

#: Tilt and vibration of the ``handpush`` scenario.
HANDPUSH_PERTURBATION = Perturbation(tilt_deg=1.5, settle_deg=0.4, vibration_accel=0.15,
                                     vibration_gyro=0.03, vibration_spread=0.3)


@dataclass(frozen=True)
class Leg:
    """
    One leg of a hand-pushed run, then a stop.

    :param name: short label.
    :param axis: ``forward`` (along the forward axis) or ``sideways`` (along the phone's +x).
    :param distance: signed distance along ``axis``, m (out-and-back: the way out).
    :param rise: time to the peak speed, s.
    :param fall: time from the peak speed to rest, s.
    :param turn: out-and-back only: time of the reversal from +v_peak to -v_peak, s (then
        ``fall`` equals ``rise``, so it comes back to its start).
    :param stop: rest after the leg, s.
    """

    name: str
    axis: str
    distance: float
    rise: float
    fall: float
    turn: float = 0.0
    stop: float = 0.0

    @property
    def duration(self) -> float:
        """Length of the leg's motion, s."""
        return self.rise + self.turn + self.fall

    @property
    def v_peak(self) -> float:
        """Signed peak speed, m/s."""
        if self.turn:  # out: v·rise/2 + v·turn/π (half the reversal); back the same
            return self.distance / (0.5 * self.rise + self.turn / math.pi)
        return 2.0 * self.distance / (self.rise + self.fall)

    @property
    def peak_accel(self) -> float:
        """Peak |acceleration| of the leg, m/s²."""
        v = abs(self.v_peak)
        ramps = [v * math.pi / (2.0 * self.rise), v * math.pi / (2.0 * self.fall)]
        return max(ramps + ([2.0 * v * math.pi / (2.0 * self.turn)] if self.turn else []))

    def steps(self, t0: float) -> tuple[tuple[float, float, float], ...]:
        """Return the leg's speed steps ``(t0, t1, dv)`` from ``t0`` s on (its signed speed)."""
        v, t1 = self.v_peak, t0 + self.rise
        if not self.turn:
            return ((t0, t1, v), (t1, t1 + self.fall, -v))
        t2 = t1 + self.turn
        return ((t0, t1, v), (t1, t2, -2.0 * v), (t2, t2 + self.fall, v))


#: The ``handpush`` layout: forward is the phone's +y, sideways its +x (to the right).
HANDPUSH_LEGS: tuple[Leg, ...] = (
    Leg('push forward', 'forward', 0.5, 0.7, 0.9, stop=1.5),
    Leg('sideways right', 'sideways', 0.3, 0.6, 0.7, stop=1.5),
    Leg('push back', 'forward', -0.5, 0.6, 0.9, stop=1.8),
    Leg('slow ramp', 'forward', 0.4, 2.6, 2.6, stop=1.5),
    Leg('out and back', 'forward', 0.4, 1.0, 1.0, turn=1.2, stop=1.5),
    Leg('sideways left', 'sideways', -0.2, 0.45, 0.55),
)


def leg_intervals(legs: tuple[Leg, ...] = HANDPUSH_LEGS) -> tuple[tuple[float, float], ...]:
    """Return each leg's ``(t0, t1)``, s since the motion start."""
    out, t = [], 0.0
    for leg in legs:
        out.append((t, t + leg.duration))
        t += leg.duration + leg.stop
    return tuple(out)


def handpush(legs: tuple[Leg, ...] = HANDPUSH_LEGS) -> Motion:
    """
    Return the legs one after the other, each from rest to rest, without turning.

    Sideways legs move along the phone's +x, which is base_link -y (v_left < 0) for the
    forward axis +y.
    """
    spans = leg_intervals(legs)
    forward, sideways = [], []
    for leg, (t0, _) in zip(legs, spans):
        if leg.axis == 'forward':
            forward += leg.steps(t0)
        elif leg.axis == 'sideways':
            sideways += [(a, b, -dv) for a, b, dv in leg.steps(t0)]
        else:
            raise ValueError(f'leg axis must be forward or sideways, got {leg.axis!r}')
    fwd, lat = SpeedProfile(tuple(forward)), SpeedProfile(tuple(sideways))
    duration = spans[-1][1]
    return Motion('handpush', duration, fwd.speed, fwd.accel, np.zeros_like,
                  lateral_speed=lat.speed, lateral_accel=lat.accel, intervals=spans)
