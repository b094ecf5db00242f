"""
The two planar dead-reckoning algorithms of Umek and Kos, per sample and over arrays.

Inputs are bias-corrected body quantities (base_link: x forward, y left, z up): forward and
leftward specific force a_fwd, a_left in m/s², and yaw rate w_z in rad/s about +z. Time steps
``dt`` are in s (from the stamps, never a nominal rate). Positions are in m in ``odom``; the
heading alpha is the yaw of base_link in odom, counter-clockwise from odom +x, unwrapped.
Complex numbers stand for planar vectors: ``x + i·y``.

Algorithm 1 (accelerometer a_fwd + gyroscope w_z, eqs. 2-3, 6-7)::

    v[n]     = v[n-1] + dt·a_fwd[n]              signed speed along base_link +x
    alpha[n] = alpha[n-1] + dt·w_z[n]
    r[n]     = r[n-1] + dt·v[n]·e^{i·alpha[n]}
    d[n]     = d[n-1] + dt·|v[n]|

Algorithm 2 (accelerometer only, eqs. 4-7)::

    V[n]     = V[n-1] + dt·(a_fwd[n] + i·a_left[n])·e^{i·alpha[n-1]}
    alpha[n] = arg V[n] if |V[n]| > min_speed else alpha[n-1]
    r[n]     = r[n-1] + dt·V[n]
    d[n]     = d[n-1] + dt·|V[n]|

Algorithm 3 (planar strapdown, beyond the paper: motion in any direction)::

    alpha[n] = alpha[n-1] + dt·w_z[n]            heading from the gyro, as Algorithm 1
    V[n]     = V[n-1] + dt·(a_fwd[n] + i·a_left[n])·e^{i·alpha[n]}
    r[n]     = r[n-1] + dt·V[n]
    d[n]     = d[n-1] + dt·|V[n]|

``(a_fwd + i·a_left)·e^{i·alpha}`` is the paper's Rot(alpha - pi/2) applied to (a_x, a_y) for a
phone with +y forward. Algorithm 2 cannot represent reversing: its speed is |V| >= 0 and its
heading is the direction of travel, so driving backwards reads as turning around. Algorithm 3
follows a phone slid sideways or an omnidirectional robot crabbing: its body velocity
``V·e^{-i·alpha}`` has a forward part ``v`` and a leftward part ``v_left``.
"""

from __future__ import annotations

import cmath
import dataclasses
from dataclasses import dataclass
import math
from typing import TypeVar

import numpy as np

_T = TypeVar('_T')


def fast_frozen_init(cls: type[_T]) -> type[_T]:
    """
    Give a frozen dataclass an ``__init__`` that stores into the instance ``__dict__``.

    The ``__init__`` that ``dataclass`` writes for a frozen class calls ``object.__setattr__``
    once per field, about 0.15 µs each: 1 to 2 µs for the per-sample :class:`PlanarState`,
    ``OdometryCovariance`` and ``Update``, a third of the tracker's step. This one has the
    same signature (names, order, defaults) and leaves the same instance (the same fields, in
    order, in its ``__dict__``), 3x faster; the class stays frozen and keeps its ``__eq__``,
    ``__hash__`` and ``__repr__``. Apply it above ``@dataclass(frozen=True)``, to a class
    without ``__post_init__``, default factories, ``init=False`` fields or slots (checked).
    """
    params = getattr(cls, '__dataclass_params__', None)
    fields = dataclasses.fields(cls)
    if (params is None or not params.frozen or hasattr(cls, '__post_init__')
            or '__slots__' in cls.__dict__
            or any(not f.init or f.kw_only or f.default_factory is not dataclasses.MISSING
                   for f in fields)):
        raise TypeError(f'{cls.__name__}: fast_frozen_init needs a plain frozen dataclass')
    namespace: dict[str, object] = {}
    args = []
    for f in fields:
        if f.default is dataclasses.MISSING:
            args.append(f.name)
        else:
            namespace[f'_default_{f.name}'] = f.default
            args.append(f'{f.name}=_default_{f.name}')
    if any(f.name in ('self', '_instance_dict') for f in fields):
        raise TypeError(f'{cls.__name__}: a field name clashes with fast_frozen_init')
    body = ''.join(f'    _instance_dict[{f.name!r}] = {f.name}\n' for f in fields)
    exec(f'def __init__(self, {", ".join(args)}):\n    _instance_dict = self.__dict__\n{body}',
         namespace)
    init = namespace['__init__']
    init.__qualname__ = f'{cls.__qualname__}.__init__'
    init.__module__ = cls.__module__
    init.__doc__ = f'Create a {cls.__name__} (see the class docstring).'
    init.__annotations__ = {**{f.name: f.type for f in fields}, 'return': None}
    cls.__init__ = init
    return cls


def running(initial: float, steps: np.ndarray) -> np.ndarray:
    """
    Return ``initial + steps[0]``, ``(initial + steps[0]) + steps[1]``, ...: a running sum.

    The same additions in the same order as a loop of ``value += step`` (``np.cumsum`` adds
    one element at a time), so a streaming sum and its batch twin agree bit for bit.
    """
    return np.cumsum(np.concatenate([[initial], steps]))[1:]


def cos_sin(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``math.cos`` and ``math.sin`` of each angle (numpy's may differ in the last bit)."""
    values = angle.tolist()
    return (np.fromiter(map(math.cos, values), dtype=np.float64, count=len(values)),
            np.fromiter(map(math.sin, values), dtype=np.float64, count=len(values)))


@fast_frozen_init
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


@dataclass(frozen=True)
class BatchResult:
    """
    Arrays of :class:`PlanarState` fields, one row per input sample (same units).

    :param x: (N,) m, odom.
    :param y: (N,) m, odom.
    :param yaw: (N,) rad, unwrapped.
    :param v: (N,) m/s.
    :param yaw_rate: (N,) rad/s.
    :param d: (N,) m.
    :param v_left: (N,) m/s, or ``None`` for the algorithms without sideways motion.
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    yaw_rate: np.ndarray
    d: np.ndarray
    v_left: np.ndarray | None = None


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
        :param a_left: unused (kept so both algorithms share one signature), m/s².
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

    def preview(self, dt: np.ndarray, a_fwd: np.ndarray, w_z: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the speed and heading :meth:`step` would give after each of several samples.

        Nothing is taken: :meth:`step_many` then integrates a prefix of them. Bit for bit
        :meth:`step`'s: each running value is a cumulative sum started at the current one (the
        same additions in the same order).

        :returns: v (m/s) and yaw (rad) after each sample.
        """
        return running(self._v, dt * a_fwd), running(self._yaw, dt * w_z)

    def step_many(self, dt: np.ndarray, v: np.ndarray, yaw: np.ndarray, w_z: np.ndarray
                  ) -> tuple[BatchResult, np.ndarray, np.ndarray]:
        """
        Integrate several samples, :meth:`step` for each, bit for bit.

        :param dt: (K,) time steps, s.
        :param v: (K,) and ``yaw``: :meth:`preview` of these samples (or a prefix of it).
        :param w_z: (K,) bias-corrected yaw rates, rad/s.
        :returns: the states after each sample, and cos(yaw), sin(yaw) of each (from
            :mod:`math`, as :meth:`step` takes them).
        """
        step = dt * v
        c, sn = cos_sin(yaw)
        x = running(self._x, step * c)
        y = running(self._y, step * sn)
        d = running(self._d, dt * np.abs(v))
        self._x, self._y, self._yaw = float(x[-1]), float(y[-1]), float(yaw[-1])
        self._v, self._d, self._rate = float(v[-1]), float(d[-1]), float(w_z[-1])
        return BatchResult(x=x, y=y, yaw=yaw, v=v, yaw_rate=np.array(w_z, dtype=np.float64),
                           d=d), c, sn

    @staticmethod
    def batch(dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray, w_z: np.ndarray,
              start: PlanarState | None = None, min_speed: float = 0.0) -> BatchResult:
        """
        Vectorised twin of :meth:`step` over arrays (same units; ``a_left`` unused).

        ``dt[k] = 0`` integrates nothing at row k (a gap). ``min_speed`` is unused.
        """
        s = start or PlanarState()
        v = s.v + np.cumsum(dt * a_fwd)
        yaw = s.yaw + np.cumsum(dt * w_z)
        step = dt * v
        x = s.x + np.cumsum(step * np.cos(yaw))
        y = s.y + np.cumsum(step * np.sin(yaw))
        d = s.d + np.cumsum(dt * np.abs(v))
        return BatchResult(x=x, y=y, yaw=yaw, v=v, yaw_rate=np.asarray(w_z, float).copy(), d=d)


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

    @staticmethod
    def batch(dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray, w_z: np.ndarray,
              start: PlanarState | None = None, min_speed: float = 0.01) -> BatchResult:
        """
        Twin of :meth:`step` over arrays (same units; ``w_z`` unused).

        The heading feeds back into the next rotation, so the recursion runs as a loop over
        plain floats; positions and path length are then cumulative sums.
        """
        s = start or PlanarState()
        n = dt.shape[0]
        vel_re = np.empty(n)
        vel_im = np.empty(n)
        yaw = np.empty(n)
        vr, vi = s.v * math.cos(s.yaw), s.v * math.sin(s.yaw)
        alpha = s.yaw
        cos, sin, atan2, hypot = math.cos, math.sin, math.atan2, math.hypot
        for k, (h, af, al) in enumerate(zip(dt.tolist(), a_fwd.tolist(), a_left.tolist())):
            c, sn = cos(alpha), sin(alpha)
            vr += h * (af * c - al * sn)
            vi += h * (af * sn + al * c)
            if hypot(vr, vi) > min_speed:
                alpha += _wrap(atan2(vi, vr) - alpha)
            vel_re[k], vel_im[k], yaw[k] = vr, vi, alpha
        speed = np.hypot(vel_re, vel_im)
        x = s.x + np.cumsum(dt * vel_re)
        y = s.y + np.cumsum(dt * vel_im)
        d = s.d + np.cumsum(dt * speed)
        prev = np.concatenate([[s.yaw], yaw[:-1]])
        with np.errstate(invalid='ignore', divide='ignore'):
            rate = np.where(dt > 0, (yaw - prev) / np.where(dt > 0, dt, 1.0), 0.0)
        return BatchResult(x=x, y=y, yaw=yaw, v=speed, yaw_rate=rate, d=d)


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

    @staticmethod
    def batch(dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray, w_z: np.ndarray,
              start: PlanarState | None = None, min_speed: float = 0.0) -> BatchResult:
        """Vectorised twin of :meth:`step` (same units; ``min_speed`` unused)."""
        s = start or PlanarState()
        yaw = s.yaw + np.cumsum(dt * w_z)
        c, sn = np.cos(yaw), np.sin(yaw)
        v0 = complex(s.v, s.v_left) * cmath.exp(1j * s.yaw)
        vel_re = v0.real + np.cumsum(dt * (a_fwd * c - a_left * sn))
        vel_im = v0.imag + np.cumsum(dt * (a_fwd * sn + a_left * c))
        x = s.x + np.cumsum(dt * vel_re)
        y = s.y + np.cumsum(dt * vel_im)
        d = s.d + np.cumsum(dt * np.hypot(vel_re, vel_im))
        return BatchResult(x=x, y=y, yaw=yaw, v=vel_re * c + vel_im * sn,
                           yaw_rate=np.asarray(w_z, float).copy(), d=d,
                           v_left=-vel_re * sn + vel_im * c)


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


def _wrap(angle: float) -> float:
    """Return ``angle`` wrapped into [-pi, pi), rad."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
