"""
Algorithms 1 and 2 of Umek and Kos and Algorithm 3, a planar strapdown: one step per sample.

Inputs are bias-corrected body quantities (base_link: x forward, y left, z up): a_fwd, a_left
in m/s², w_z in rad/s about +z, and ``dt`` in s from the stamps. Positions are in m in odom,
the heading alpha in rad, counter-clockwise from odom +x, unwrapped; complex numbers stand for
planar vectors. The equations: docs/equations.md, *The algorithms*.
"""

from __future__ import annotations

import cmath
import dataclasses
from dataclasses import dataclass
import math
from operator import attrgetter

import numpy as np


@dataclass(frozen=True)
class PlanarState:
    """
    Planar pose and velocity after one sample.

    :param x: position along odom +x, m.
    :param y: position along odom +y, m.
    :param yaw: heading alpha, rad, counter-clockwise from odom +x, unwrapped.
    :param v: speed along base_link +x, m/s (signed for Algorithm 1, >= 0 for Algorithm 2).
    :param yaw_rate: heading rate, rad/s about +z (bias-corrected w_z for Algorithm 1; the
        change of alpha over dt for Algorithm 2).
    :param d: path length travelled, m (eq. 7).
    :param v_left: velocity along base_link +y, m/s (Algorithm 3; 0 for Algorithms 1 and 2,
        which assume no sideways motion).
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    yaw_rate: float = 0.0
    d: float = 0.0
    v_left: float = 0.0


#: The fields of :class:`PlanarState`, in order.
STATE_FIELDS = tuple(f.name for f in dataclasses.fields(PlanarState))


class Algorithm1:
    """Accelerometer + gyroscope dead reckoning (eqs. 2-3, 6-7), one sample at a time."""

    number = 1

    def __init__(self, start: PlanarState | None = None) -> None:
        """Start at ``start`` (default: the origin, heading 0, at rest)."""
        s = start or PlanarState()
        self._x, self._y, self._yaw, self._v, self._d = s.x, s.y, s.yaw, s.v, s.d
        self._rate = s.yaw_rate

    def step(self, dt: float, a_fwd: float, a_left: float, w_z: float) -> PlanarState:
        """
        Integrate one sample; ``a_left`` is unused by this algorithm.

        :param dt: time since the previous sample, s.
        :param a_fwd: bias-corrected forward specific force, m/s².
        :param a_left: unused (kept so the three algorithms share one signature), m/s².
        :param w_z: bias-corrected yaw rate, rad/s about +z.
        :returns: the state after the sample.
        """
        v = self._v + dt * a_fwd
        yaw = self._yaw + dt * w_z
        step = dt * v
        x = self._x + step * math.cos(yaw)
        y = self._y + step * math.sin(yaw)
        d = self._d + dt * abs(v)
        self._x, self._y, self._yaw, self._v, self._d, self._rate = x, y, yaw, v, d, w_z
        return PlanarState(x=x, y=y, yaw=yaw, v=v, yaw_rate=w_z, d=d)


class Algorithm2:
    """Accelerometer-only dead reckoning (eqs. 4-7), heading from the velocity direction."""

    number = 2

    def __init__(self, start: PlanarState | None = None, min_speed: float = 0.01) -> None:
        """
        Start at ``start`` (default: origin, at rest), velocity ``v·e^{i·yaw}``.

        :param min_speed: below this |V| (m/s) the heading is held, since arg V is noise.
        """
        s = start or PlanarState()
        self._r = complex(s.x, s.y)
        self._vel = s.v * cmath.exp(1j * s.yaw)
        self._yaw, self._d = s.yaw, s.d
        self._min_speed = min_speed

    def step(self, dt: float, a_fwd: float, a_left: float, w_z: float) -> PlanarState:
        """
        Integrate one sample; ``w_z`` is unused by this algorithm.

        :param dt: time since the previous sample, s.
        :param a_fwd: bias-corrected forward specific force, m/s².
        :param a_left: bias-corrected leftward specific force, m/s².
        :param w_z: unused (the heading comes from the velocity), rad/s.
        :returns: the state after the sample.
        """
        yaw0 = self._yaw
        vel = self._vel + dt * complex(a_fwd, a_left) * complex(math.cos(yaw0), math.sin(yaw0))
        speed = abs(vel)
        yaw = yaw0
        if speed > self._min_speed:
            yaw = yaw0 + _wrap(math.atan2(vel.imag, vel.real) - yaw0)
        r = self._r + dt * vel
        d = self._d + dt * speed
        rate = (yaw - yaw0) / dt if dt > 0 else 0.0
        self._vel, self._yaw, self._r, self._d = vel, yaw, r, d
        return PlanarState(x=r.real, y=r.imag, yaw=yaw, v=speed, yaw_rate=rate, d=d)


class Algorithm3:
    """Planar strapdown: heading from the gyro, 2-D velocity from both accelerometer axes."""

    number = 3

    def __init__(self, start: PlanarState | None = None) -> None:
        """Start at ``start`` (default: origin, at rest), body velocity (v, v_left)."""
        s = start or PlanarState()
        self._r = complex(s.x, s.y)
        self._yaw, self._d = s.yaw, s.d
        self._vel = complex(s.v, s.v_left) * cmath.exp(1j * s.yaw)

    def step(self, dt: float, a_fwd: float, a_left: float, w_z: float) -> PlanarState:
        """
        Integrate one sample.

        :param dt: time since the previous sample, s.
        :param a_fwd: bias-corrected forward specific force, m/s².
        :param a_left: bias-corrected leftward specific force, m/s².
        :param w_z: bias-corrected yaw rate, rad/s about +z.
        :returns: the state after the sample.
        """
        yaw = self._yaw + dt * w_z
        c, sn = math.cos(yaw), math.sin(yaw)
        vel = self._vel + dt * complex(a_fwd * c - a_left * sn, a_fwd * sn + a_left * c)
        r = self._r + dt * vel
        d = self._d + dt * abs(vel)
        self._vel, self._yaw, self._r, self._d = vel, yaw, r, d
        # Body velocity: V rotated back by the heading.
        v = vel.real * c + vel.imag * sn
        v_left = -vel.real * sn + vel.imag * c
        return PlanarState(x=r.real, y=r.imag, yaw=yaw, v=v, yaw_rate=w_z, d=d, v_left=v_left)


ALGORITHMS = {1: Algorithm1, 2: Algorithm2, 3: Algorithm3}


def make_algorithm(number: int, start: PlanarState | None = None,
                   min_speed: float = 0.01) -> Algorithm1 | Algorithm2 | Algorithm3:
    """Return a fresh integrator for algorithm ``number`` (1, 2 or 3)."""
    if number == 1:
        return Algorithm1(start)
    if number == 2:
        return Algorithm2(start, min_speed=min_speed)
    if number == 3:
        return Algorithm3(start)
    raise ValueError(f'algorithm must be 1, 2 or 3, got {number!r}')


def integrate(number: int, dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray,
              w_z: np.ndarray, start: PlanarState | None = None,
              min_speed: float = 0.01) -> dict[str, np.ndarray]:
    """
    Run algorithm ``number``'s :meth:`step` over arrays of bias-corrected samples.

    :param dt: (N,) time steps, s; ``a_fwd``, ``a_left`` (N,) m/s², base_link; ``w_z`` (N,)
        rad/s about +z.
    :param start: the state before the first sample (default: origin, at rest).
    :returns: the state after each sample: each field of :class:`PlanarState` (same units)
        as an (N,) array, by name.
    """
    step = make_algorithm(number, start, min_speed).step
    values = attrgetter(*STATE_FIELDS)
    rows = [values(step(h, f, lft, w)) for h, f, lft, w in zip(
        np.asarray(dt, np.float64).tolist(), np.asarray(a_fwd, np.float64).tolist(),
        np.asarray(a_left, np.float64).tolist(), np.asarray(w_z, np.float64).tolist())]
    cols = np.array(rows, dtype=np.float64).reshape(len(rows), len(STATE_FIELDS)).T
    return dict(zip(STATE_FIELDS, cols))


def _wrap(angle: float) -> float:
    """Return ``angle`` wrapped into [-pi, pi), rad."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
