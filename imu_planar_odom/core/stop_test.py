"""
The adaptive part of the stop test: evidence over still windows against prior odds.

:class:`StopOdds` accumulates, over one moving segment, what the prior odds of a stop need
(the integrated specific force, how much the phone shook, the time since the last stop) and
the evidence the stillness windows give
(:class:`~imu_planar_odom.core.stationary.StationaryDetector`). The decision, after
Wahlström, Skog et al. (Bayesian adaptive thresholding of zero-velocity detectors):
docs/drift_control.md, *Stops: zero-velocity updates*.
"""

from __future__ import annotations

import math

from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import VX, VY
import numpy as np

#: While the windows stay still, the evidence for a stop grows by one window's worth every
#: this many windows.
EVIDENCE_WINDOWS = 4.0


def velocity_rows(state: PlanarState, algorithm: int) -> tuple[list[int], np.ndarray]:
    """
    Return the covariance rows of the velocity and the velocity they hold, m/s.

    Algorithm 1: the speed along the heading; 2 and 3: the odom velocity (x, y).
    """
    if algorithm == 1:
        return [VX], np.array([state.v])
    c, sn = math.cos(state.yaw), math.sin(state.yaw)
    return [VX, VY], np.array([state.v * c - state.v_left * sn,
                               state.v * sn + state.v_left * c])


class StopOdds:
    """
    Evidence and prior odds of a stop over one moving segment (mutable, one pipeline).

    :param cfg: the settings (``zupt_motion_accel``, ``zupt_stop_time``, ``zupt_push_error``).
    :param noise_var: the rest noise of the accelerometer, (m/s²)² (per axis).
    """

    def __init__(self, cfg: TrackerConfig, noise_var: float) -> None:
        """Create for ``cfg``; call :meth:`restart` when a segment starts."""
        self._cfg = cfg
        self._noise_var = noise_var
        self._motion_var = cfg.zupt_motion_accel ** 2
        self.restart(0)

    def restart(self, stamp_ns: int) -> None:
        """Start a segment (the phone starts moving) at ``stamp_ns``."""
        self.since_ns = stamp_ns
        self.evidence = 0.0
        self._push = 0.0
        self._shake = 0.0
        self._windows = 0

    def moved(self, dt: float, a_fwd: float, a_left: float) -> None:
        """Add one integrated sample: ``dt`` s of bias-corrected specific force, m/s²."""
        self._push += dt * (abs(a_fwd) + abs(a_left))

    def window(self, llr: float, shake: float, samples: int) -> float:
        """
        Add one full window's log-likelihood ratio and vibration; return the evidence.

        The evidence is the window's ratio, growing while the windows stay still (a long
        still interval outweighs a drifted velocity estimate), reset by a window that is not.
        """
        self._shake += shake
        self._windows += 1
        ev = self.evidence
        ev = max(llr, ev + llr / (EVIDENCE_WINDOWS * max(samples, 1))) if llr > 0.0 else llr
        self.evidence = ev
        return ev

    def log_odds(self, p: np.ndarray, state: PlanarState, stamp_ns: int) -> float:
        """
        Return the prior log-odds of a stop at ``stamp_ns``.

        ``-½·v̂ᵀ·P_v⁻¹·v̂`` (the density of v = 0 under N(v̂, P_v), against its peak) plus the
        time since the last stop over ``zupt_stop_time``. P_v is the covariance's (``p``),
        plus (``zupt_push_error``·∫|a|dt)² on each axis times the share of
        ``zupt_motion_accel`` the phone shook: the part of the specific force a hand's push
        leaves unexplained (tilt, vibration, scale), which the noise model does not hold; a
        smooth ride (a machine, a simulation without vibration) keeps the covariance's own.
        """
        cfg = self._cfg
        shake = (max(self._shake / max(self._windows, 1) - 1.0, 0.0) * self._noise_var
                 / self._motion_var)
        extra = cfg.zupt_push_error * self._push
        extra = extra * extra * min(shake, 1.0) + 1e-12
        rows, v = velocity_rows(state, cfg.algorithm)
        if len(rows) == 1:
            m2 = v[0] * v[0] / (p[VX, VX] + extra)
        else:
            vx, vy = v.tolist()
            pxx, pxy, pyy = p[VX, VX] + extra, p[VX, VY], p[VY, VY] + extra
            m2 = (pyy * vx * vx - 2.0 * pxy * vx * vy + pxx * vy * vy) / (pxx * pyy - pxy * pxy)
        return -0.5 * m2 + (stamp_ns - self.since_ns) * 1e-9 / cfg.zupt_stop_time
