"""
Tilt tracking (``tilt_tracking``): the tilt change since the phone was last levelled.

The offsets subtracted are the mean specific force of the last rest; while the phone moves,
:class:`TiltChange` propagates its roll (about base_link +x) and pitch (about +y) since then
with the gyro's bias-corrected x and y rates, and the gravity they put into the horizontal
axes is removed. At a stop the phone is levelled again; the tilt error a stop shows, grown
over the segment, tells the x/y gyro biases. The equations: docs/equations.md, *Tilt
tracking*.
"""

from __future__ import annotations

from imu_planar_odom.core.covariance import BWX, BWY
import numpy as np


class TiltChange:
    """
    Roll and pitch since the last levelling, rad, base_link (mutable, one pipeline).

    :param gravity: |g| at rest, m/s².
    """

    def __init__(self, gravity: float) -> None:
        """Start level."""
        self.gravity = gravity
        self.level(0)

    def level(self, stamp_ns: int) -> None:
        """Level the phone at ``stamp_ns`` (a rest): the tilt change starts at 0."""
        self.roll = 0.0
        self.pitch = 0.0
        self.level_ns = stamp_ns

    def ramp(self, p: np.ndarray, rows: list[int], v: np.ndarray, t: float) -> complex:
        """
        Return the tilt error's pull at a stop (m/s², forward + i·left, base_link), from P.

        The velocity ``v`` at the stop (in the covariance ``rows``) is split between the
        offset and the gyro x/y bias errors as the covariance weighs them (the Kalman update
        of a zero-velocity measurement): a bias error δb_w tilts the phone by -δb_w·τ, a force
        error ``g·(-δb_wy, δb_wx)·τ`` that ramps over the segment's ``t`` s to this value.
        """
        pvv = p[np.ix_(rows, rows)]
        if t <= 0.0 or np.linalg.det(pvv) <= 0.0:
            return 0j
        d = p[:, rows] @ np.linalg.solve(pvv, v)
        g = self.gravity
        return complex(-g * d[BWY], g * d[BWX]) * t

    def bias_error(self, f_mean: float, l_mean: float, reference: tuple[float, float],
                   stamp_ns: int) -> tuple[float, float, float]:
        """
        Return the gyro bias errors a stop shows: about base_link +x and +y, rad/s; and T, s.

        At rest the levelled force (the stop's means ``f_mean``, ``l_mean``, m/s², with the
        tilt change removed) should equal the last levelling's ``reference``: it errs by
        ``g·(δpitch, -δroll)``, grown over the ``T`` s since, so the biases are off by
        ``(δroll, δpitch)/T``.
        """
        t = (stamp_ns - self.level_ns) * 1e-9
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        g = self.gravity
        e_f = f_mean + g * self.pitch - reference[0]
        e_l = l_mean - g * self.roll - reference[1]
        return -e_l / (g * t), e_f / (g * t), t
