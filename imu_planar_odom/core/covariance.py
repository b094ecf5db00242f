"""
The Odometry covariance: one error-state recursion, ``P <- F·P·Fᵀ + G·Q·Gᵀ``, per sample.

The error state (:data:`STATE`) is position (m, odom), heading (rad), velocity (m/s) and the
errors of the subtracted biases (m/s², base_link; rad/s); the process noise (:data:`NOISE`) is
white accelerometer and gyro noise at the long-run level of :mod:`imu_planar_odom.core.noise`.
:class:`ErrorCovariance` holds P and writes F and G per step; :class:`OdometryCovariance` is
what is published. The equations, the zero-velocity update, the timing term and the
assumptions: docs/equations.md, *The covariance recursion*.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.core.bias import RestBias
import numpy as np

#: Variance published for what this odometry does not observe (z, roll, pitch, ...).
UNOBSERVED_VARIANCE = 1e6
#: The error state, in the order of the rows and columns of P: roll and pitch are the tilt
#: change's errors about base_link +x and +y (rad; ``tilt_tracking``), b_wx and b_wy the gyro
#: biases' about the same axes (rad/s).
STATE = ('x', 'y', 'yaw', 'v_x', 'v_y', 'b_fwd', 'b_left', 'b_wz', 'roll', 'pitch', 'b_wx',
         'b_wy')
X, Y, YAW, VX, VY, BF, BL, BW, ROLL, PITCH, BWX, BWY = range(len(STATE))
#: The process noise, in the order of the columns of G.
NOISE = ('n_fwd', 'n_left', 'n_wz', 'n_wx', 'n_wy')

ArrayOrFloat = np.ndarray | float


@dataclass(frozen=True)
class NoiseModel:
    """
    Noise levels and bias uncertainties, base_link (x forward, y left, z up).

    :param sigma_a: white noise of a_fwd per sample, m/s² (use the long-run value).
    :param sigma_w: white noise of w_z per sample, rad/s.
    :param se_a: standard error of the a_fwd bias, m/s².
    :param se_w: standard error of the w_z bias, rad/s.
    :param algorithm: 1, 2 or 3.
    :param min_speed: Algorithm 2's heading hold speed, m/s.
    :param sigma_a_left: white noise of a_left per sample, m/s² (``None``: ``sigma_a``).
    :param se_a_left: standard error of the a_left bias, m/s² (``None``: ``se_a``).
    :param timing_samples: the pose's timing error in samples: the rectangle rule puts the
        pose at stamp t_n about one sample ahead, an error of dt·V along the velocity; its
        outer product times this squared is published with the pose. 0: off.
    :param gravity: |g|, m/s², for the tilt rows; 0: tilt tracking off (the rows stay 0).
    :param sigma_w_xy: white noise of w_x and w_y per sample, rad/s.
    :param se_w_xy: standard error of the w_x and w_y biases, rad/s.
    """

    sigma_a: float
    sigma_w: float
    se_a: float
    se_w: float
    algorithm: int
    min_speed: float
    sigma_a_left: float | None = None
    se_a_left: float | None = None
    timing_samples: float = 1.0
    gravity: float = 0.0
    sigma_w_xy: float = 0.0
    se_w_xy: float = 0.0

    @property
    def sigma_fwd(self) -> float:
        """White noise of a_fwd, m/s²."""
        return self.sigma_a

    @property
    def sigma_left(self) -> float:
        """White noise of a_left, m/s²."""
        return self.sigma_a if self.sigma_a_left is None else self.sigma_a_left

    @property
    def var_b_fwd(self) -> float:
        """Variance of the a_fwd bias error, (m/s²)²."""
        return self.se_a * self.se_a

    @property
    def var_b_left(self) -> float:
        """Variance of the a_left bias error, (m/s²)²."""
        se = self.se_a if self.se_a_left is None else self.se_a_left
        return se * se

    @property
    def var_b_w(self) -> float:
        """Variance of the w_z bias error, (rad/s)²."""
        return self.se_w * self.se_w

    @classmethod
    def from_bias(cls, bias: RestBias, algorithm: int, min_speed: float,
                  tilt: bool = False) -> NoiseModel:
        """
        Build the model from a :class:`RestBias` (a rest window, or the estimate after a stop).

        The bias variances are the standard errors the estimate reports (``a_fwd_se``,
        ``a_left_se``, ``w_z_se``). The white noise is the long-run standard deviation when
        the bias carries it (``accel_lr_std``, ``gyro_lr_std``: phone frame, like
        ``accel_std``), else the per-sample ``accel_std``/``gyro_std`` (which under-states
        the noise of merged phone data: see :mod:`imu_planar_odom.core.noise`). Like
        :attr:`RestBias.a_fwd_std`, a_fwd and a_left get the RMS of the phone x and y values;
        so do the w_x and w_y rows with ``tilt`` (tilt tracking; else they stay 0).
        """
        lr_a = getattr(bias, 'accel_lr_std', None)
        lr_g = getattr(bias, 'gyro_lr_std', None)
        sigma_a = (math.hypot(lr_a[0], lr_a[1]) / math.sqrt(2.0) if lr_a is not None
                   else bias.a_fwd_std)
        sigma_w = lr_g[2] if lr_g is not None else bias.gyro_std[2]
        tilt_terms = {}
        if tilt:
            g_std = lr_g if lr_g is not None else bias.gyro_std
            tilt_terms = {
                'gravity': bias.gravity,
                'sigma_w_xy': float(math.hypot(g_std[0], g_std[1]) / math.sqrt(2.0)),
                'se_w_xy': float(math.hypot(bias.w_x_se, bias.w_y_se) / math.sqrt(2.0))}
        return cls(sigma_a=float(sigma_a), sigma_w=float(sigma_w), se_a=bias.a_fwd_se,
                   se_w=bias.w_z_se, algorithm=algorithm, min_speed=min_speed,
                   sigma_a_left=float(sigma_a), se_a_left=bias.a_left_se, **tilt_terms)


class OdometryCovariance(NamedTuple):
    """
    The published covariance: pose (x, y, yaw) in odom and twist (v, v_left, yaw rate).

    Fields are floats (one sample) or (N,) arrays (a whole track). A named tuple: made once
    per integrated sample, it costs a fifth of a frozen dataclass.

    :param x_x: var(x), m²; ``x_y`` cov(x, y), m²; ``y_y`` var(y), m².
    :param x_yaw: cov(x, yaw), m·rad; ``y_yaw`` likewise.
    :param yaw_yaw: var(yaw), rad².
    :param v_v: var of the speed along base_link +x, (m/s)².
    :param v_vl: cov(v, v_left), (m/s)².
    :param vl_vl: var of v_left, (m/s)² (:data:`UNOBSERVED_VARIANCE` for Algorithms 1, 2).
    :param v_w: cov(v, yaw rate), m/s·rad/s; ``vl_w`` likewise for v_left.
    :param w_w: var of the yaw rate, (rad/s)² (unobserved for Algorithm 2).
    """

    x_x: ArrayOrFloat
    x_y: ArrayOrFloat
    y_y: ArrayOrFloat
    x_yaw: ArrayOrFloat
    y_yaw: ArrayOrFloat
    yaw_yaw: ArrayOrFloat
    v_v: ArrayOrFloat
    v_vl: ArrayOrFloat
    vl_vl: ArrayOrFloat
    v_w: ArrayOrFloat
    vl_w: ArrayOrFloat
    w_w: ArrayOrFloat

    def pose_matrix(self) -> np.ndarray:
        """Return the (x, y, yaw) covariance, shape (3, 3) or (N, 3, 3)."""
        return _sym3(self.x_x, self.x_y, self.x_yaw, self.y_y, self.y_yaw, self.yaw_yaw)

    def twist_matrix(self) -> np.ndarray:
        """Return the (v, v_left, yaw rate) covariance, shape (3, 3) or (N, 3, 3)."""
        return _sym3(self.v_v, self.v_vl, self.v_w, self.vl_vl, self.vl_w, self.w_w)


#: The fields of :class:`OdometryCovariance`, in order.
COVARIANCE_FIELDS = OdometryCovariance._fields


def _sym3(a: ArrayOrFloat, b: ArrayOrFloat, c: ArrayOrFloat, d: ArrayOrFloat,
          e: ArrayOrFloat, f: ArrayOrFloat) -> np.ndarray:
    """Return [[a, b, c], [b, d, e], [c, e, f]] stacked on the last two axes."""
    a, b, c, d, e, f = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                             for v in (a, b, c, d, e, f)))
    return np.stack([np.stack([a, b, c], -1), np.stack([b, d, e], -1),
                     np.stack([c, e, f], -1)], -2)


def yaw_rate_variance(model: NoiseModel) -> float:
    """
    Return the variance of the published yaw rate, (rad/s)².

    Algorithms 1 and 3 publish the bias-corrected gyro: its per-sample noise plus the bias
    error. Algorithm 2 differentiates arg V, which the rest window says nothing about.
    """
    if model.algorithm in (1, 3):
        return model.sigma_w ** 2 + model.se_w ** 2
    return UNOBSERVED_VARIANCE


class ErrorCovariance:
    """
    The error-state covariance P of one pipeline: one :meth:`step` per integrated sample.

    :attr:`p` is the covariance over :data:`STATE` (its first 8 rows without tilt tracking);
    :attr:`current` the published form after the last call.
    """

    def __init__(self, model: NoiseModel, start: PlanarState | None = None) -> None:
        """
        Start at ``start`` (default: the origin, at rest), known exactly: a calibration.

        :param model: noise and bias variances of the first segment.
        """
        if model.algorithm not in (1, 2, 3):
            raise ValueError(f'algorithm must be 1, 2 or 3, got {model.algorithm!r}')
        # The tilt rows and their noises exist with tilt tracking only (Algorithms 1, 3).
        self._tilt = bool(model.gravity) and model.algorithm != 2
        n, k = (len(STATE), len(NOISE)) if self._tilt else (ROLL, 3)
        self._f = np.eye(n)
        self._f_t = self._f.T
        #: G·√Q: G is kept scaled by the noise, so that G·Q·Gᵀ is one product.
        self._g = np.zeros((n, k))
        self._g_t = self._g.T
        # Views of the rows that δr += h·δV composes: velocity rows in, position rows out.
        self._fv, self._fr = self._f[VX:VY + 1], self._f[X:Y + 1]
        self._gv, self._gr = self._g[VX:VY + 1], self._g[X:Y + 1]
        self.p = np.zeros((n, n))
        self._alg = model.algorithm
        self._yaw = 0.0
        self.restart(model, start or PlanarState())

    def restart(self, model: NoiseModel, start: PlanarState | None = None
                ) -> OdometryCovariance:
        """
        Restart the biases, estimated afresh, independent of the pose: at rest from now on.

        The pose block of P carries; the velocity error is zero; the bias block is
        ``diag(var δb_f, var δb_l, var δb_w)`` of ``model``.

        :param start: the state integration resumes from (its heading matters to
            Algorithm 2); default: where the last step left it.
        :returns: the covariance at rest (also :attr:`current`).
        """
        self.model = model
        if start is not None:
            self._yaw = start.yaw
        p = self.p
        p[VX:, :] = 0.0
        p[:VX, VX:] = 0.0
        p[BF, BF], p[BL, BL], p[BW, BW] = model.var_b_fwd, model.var_b_left, model.var_b_w
        if self._tilt != (bool(model.gravity) and model.algorithm != 2):
            raise ValueError('a restart cannot switch tilt tracking on or off')
        if self._tilt:  # levelled afresh: the tilt change starts at 0
            p[ROLL:, :] = 0.0
            p[:, ROLL:] = 0.0
            p[BWX, BWX] = p[BWY, BWY] = model.se_w_xy ** 2
        self._gravity = model.gravity
        self._sigma = (model.sigma_fwd, model.sigma_left, model.sigma_w, model.sigma_w_xy)
        self._sw2 = model.sigma_w ** 2
        self._hold2 = model.min_speed ** 2
        self._tk2 = model.timing_samples ** 2
        return self.zupt()

    def zupt(self, conditioned: bool = False) -> OdometryCovariance:
        """
        Apply a zero-velocity update: the velocity error is zero; pose and biases carry.

        :param conditioned: the pose estimate was corrected with what the velocity at the stop
            reveals (``zupt_pose_correction``): P is first conditioned on the velocity error,
            ``P <- P - P·Hᵀ·(H·P·Hᵀ)⁻¹·H·P`` with H the observed velocity rows (``v_x``
            for Algorithm 1, ``v_x, v_y`` for 2 and 3), the update of a measurement V = 0.
            Otherwise the pose estimate stays as it was, and so does its error.
        :returns: the covariance at rest (also :attr:`current`).
        """
        p = self.p
        if conditioned:
            rows = [VX] if self._alg == 1 else [VX, VY]
            pvv = p[np.ix_(rows, rows)]
            if np.linalg.det(pvv) > 0.0:
                pv = p[:, rows]
                p -= pv @ np.linalg.solve(pvv, pv.T)
        p[VX:VY + 1, :] = 0.0
        p[:, VX:VY + 1] = 0.0
        self._ht = 0.0
        pl = p.tolist()
        lateral = 0.0 if self._alg == 3 else UNOBSERVED_VARIANCE
        self.current = OdometryCovariance(
            pl[X][X], pl[X][Y], pl[Y][Y], pl[X][YAW], pl[Y][YAW], pl[YAW][YAW], 0.0, 0.0,
            lateral, 0.0, 0.0, yaw_rate_variance(self.model))
        return self.current

    def step(self, dt: float, state: PlanarState, a_fwd: float, a_left: float
             ) -> OdometryCovariance:
        """
        Advance by one integrated sample: ``P <- F·P·Fᵀ + G·Q·Gᵀ``.

        :param dt: the sample's time step, s.
        :param state: the algorithm's state after the sample (odom / base_link).
        :param a_fwd: the bias-corrected forward specific force of the sample, m/s²
            (``a_left`` leftward).
        :returns: the covariance after the sample (also kept as :attr:`current`).
        """
        h = dt
        yaw = state.yaw
        c, sn = math.cos(yaw), math.sin(yaw)
        if self._alg == 1:
            vx, vy = self._fill1(h, state.v, c, sn)
        else:
            vx = state.v * c - state.v_left * sn
            vy = state.v * sn + state.v_left * c
            self._fill23(h, a_fwd, a_left, c, sn, vx, vy)
        if self._tilt:
            self._fill_tilt(h, state.yaw_rate, c, sn)
        f, g, p = self._f, self._g, self.p
        fp = np.dot(f, p)
        # cov(state, published rate error m - δb_w) = G·Q[:, w] - F·P[:, b_wz], P before the step.
        sw, fpi, gi = self._sigma[2], fp.item, g.item
        cw_yaw, cw_vx, cw_vy = (gi(k, 2) * sw - fpi(k, BW) for k in (YAW, VX, VY))
        np.dot(fp, self._f_t, out=p)
        p += np.dot(g, self._g_t)
        pl = p.tolist()
        if h > 0.0:
            self._ht = h
        self._yaw = yaw
        k2, ht = self._tk2, self._ht
        tx, ty = ht * vx, ht * vy
        x_x, x_y, y_y = pl[X][X] + k2 * tx * tx, pl[X][Y] + k2 * tx * ty, pl[Y][Y] + k2 * ty * ty
        pose = (x_x, x_y, y_y, pl[X][YAW], pl[Y][YAW], pl[YAW][YAW])
        if self._alg == 1:
            cov = OdometryCovariance(*pose, pl[VX][VX], 0.0, UNOBSERVED_VARIANCE, cw_vx, 0.0,
                                     pl[BW][BW] + self._sw2)
        elif self._alg == 3:
            cov = OdometryCovariance(*pose, *_body_twist(pl, (cw_yaw, cw_vx, cw_vy), vx, vy,
                                                         c, sn), pl[BW][BW] + self._sw2)
        else:
            speed = math.hypot(vx, vy)
            ex, ey = (vx / speed, vy / speed) if speed > 0.0 else (c, sn)
            v_v = ex * ex * pl[VX][VX] + 2.0 * ex * ey * pl[VX][VY] + ey * ey * pl[VY][VY]
            cov = OdometryCovariance(*pose, v_v, 0.0, UNOBSERVED_VARIANCE, 0.0, 0.0,
                                     UNOBSERVED_VARIANCE)
        self.current = cov
        return cov

    def _fill1(self, h: float, v: float, c: float, sn: float) -> tuple[float, float]:
        """
        Write Algorithm 1's F and G·√Q for one step; return its world velocity, m/s.

        Rows: ``δalpha += h·(m - δb_w)``, ``δv += h·(n_f - δb_f)``, then
        ``δr += h·(u·δv + i·v·u·δalpha)`` with the new δv and δalpha.
        """
        f, g = self._f, self._g
        sf, _, sw, _ = self._sigma
        vx, vy = v * c, v * sn
        jx, jy = -vy, vx  # i·v·u: the position's sensitivity to the heading error
        hh = h * h
        f[YAW, BW], g[YAW, 2] = -h, h * sw
        f[VX, BF], g[VX, 0] = -h, h * sf
        f[X, YAW], f[X, VX], f[X, BF], f[X, BW] = h * jx, h * c, -hh * c, -hh * jx
        f[Y, YAW], f[Y, VX], f[Y, BF], f[Y, BW] = h * jy, h * sn, -hh * sn, -hh * jy
        g[X, 0], g[X, 2] = hh * c * sf, hh * jx * sw
        g[Y, 0], g[Y, 2] = hh * sn * sf, hh * jy * sw
        return vx, vy

    def _fill23(self, h: float, a_fwd: float, a_left: float, c: float, sn: float,
                vx: float, vy: float) -> None:
        """
        Write Algorithm 2's or 3's F and G·√Q for one step (world velocity ``vx``, ``vy``).

        Rows: the heading (3: ``δalpha += h·(m - δb_w)``), the velocity
        ``δV += h·(u·(ñ - δb) + i·A·δalpha)`` (3: with the new heading and its error; 2: the
        previous ones), the heading arg V (2), then ``δr += h·δV`` with the new δV.
        """
        f, g = self._f, self._g
        sf, sl, sw, _ = self._sigma
        three = self._alg == 3
        rc, rs = (c, sn) if three else (math.cos(self._yaw), math.sin(self._yaw))
        # i·A, A = (a_fwd + i·a_left)·u: the velocity's sensitivity to the heading error.
        jx, jy = -(a_fwd * rs + a_left * rc), a_fwd * rc - a_left * rs
        if three:
            f[YAW, BW], g[YAW, 2] = -h, h * sw
        for row, ja, r0, r1 in ((VX, jx, rc, -rs), (VY, jy, rs, rc)):
            f[row, BF], f[row, BL], f[row, YAW] = -h * r0, -h * r1, h * ja
            g[row, 0], g[row, 1] = h * r0 * sf, h * r1 * sl
            if three:  # through the new heading error: its gyro noise and bias too
                f[row, BW], g[row, 2] = -h * h * ja, h * h * ja * sw
        if not three:
            # δalpha = (V_x·δV_y - V_y·δV_x)/|V|² (the rows above), or held at low speed.
            speed2 = vx * vx + vy * vy
            ax, ay = (-vy / speed2, vx / speed2) if speed2 > self._hold2 else (0.0, 0.0)
            moving = ax != 0.0 or ay != 0.0
            f[YAW, YAW] = h * (ax * jx + ay * jy) if moving else 1.0
            f[YAW, VX], f[YAW, VY] = ax, ay
            f[YAW, BF], f[YAW, BL] = -h * (ax * rc + ay * rs), h * (ax * rs - ay * rc)
            g[YAW, 0], g[YAW, 1] = h * sf * (ax * rc + ay * rs), h * sl * (ay * rc - ax * rs)
        np.multiply(self._fv, h, out=self._fr)
        f[X, X] = f[Y, Y] = 1.0
        np.multiply(self._gv, h, out=self._gr)

    def _fill_tilt(self, h: float, w_z: float, c: float, sn: float) -> None:
        """
        Write the tilt rows (``tilt_tracking``, Algorithms 1 and 3) and their pull for one step.

        Rows: ``δroll += h·(n_wx - δb_wx + w_z·δpitch)``, ``δpitch += h·(n_wy - δb_wy -
        w_z·δroll)``; the levelled specific force errs by ``g·(δpitch, -δroll)`` (base_link)
        with the new tilt errors, so the velocity gains ``h`` times that (rotated into odom
        for 3), and the position, through the new velocity, ``h`` times the velocity's.
        """
        f, g = self._f, self._g
        sxy, grav = self._sigma[3], self._gravity
        hw, hs = h * w_z, h * sxy
        f[ROLL, BWX], f[ROLL, PITCH], g[ROLL, 3] = -h, hw, hs
        f[PITCH, BWY], f[PITCH, ROLL], g[PITCH, 4] = -h, -hw, hs
        # The new tilt rows over the columns (roll, pitch, b_wx, b_wy) and noises (n_wx, n_wy).
        roll_f, pitch_f = (1.0, hw, -h, 0.0), (-hw, 1.0, 0.0, -h)
        roll_g, pitch_g = (hs, 0.0), (0.0, hs)
        hg = h * grav
        if self._alg == 1:
            rows = ((VX, tuple(hg * v for v in pitch_f), tuple(hg * v for v in pitch_g)),)
            pos = ((X, VX, h * c), (Y, VX, h * sn))
        else:
            rows = ((VX, tuple(hg * (c * p + sn * r) for p, r in zip(pitch_f, roll_f)),
                     tuple(hg * (c * p + sn * r) for p, r in zip(pitch_g, roll_g))),
                    (VY, tuple(hg * (sn * p - c * r) for p, r in zip(pitch_f, roll_f)),
                     tuple(hg * (sn * p - c * r) for p, r in zip(pitch_g, roll_g))))
            pos = ((X, VX, h), (Y, VY, h))
        for row, fv, gv in rows:
            f[row, ROLL:] = fv
            g[row, 3:] = gv
        for row, vrow, k in pos:
            f[row, ROLL:] = k * f[vrow, ROLL:]
            g[row, 3:] = k * g[vrow, 3:]


def _body_twist(pl: list[list[float]], cw: tuple[float, float, float], vx: float, vy: float,
                c: float, s: float) -> tuple[float, float, float, float, float]:
    """
    Return (v_v, v_vl, vl_vl, v_w, vl_w) of the body velocity e^{-i·alpha}·V (Algorithm 3).

    Its error is R(-alpha)·(δV - i·V·δalpha); ``cw`` is the covariance of (yaw, v_x, v_y) with
    the published yaw rate's error.
    """
    aa, avx, avy = pl[YAW][YAW], pl[YAW][VX], pl[YAW][VY]
    qxx = pl[VX][VX] + 2.0 * vy * avx + vy * vy * aa
    qxy = pl[VX][VY] - vx * avx + vy * avy - vx * vy * aa
    qyy = pl[VY][VY] - 2.0 * vx * avy + vx * vx * aa
    qxw = cw[1] + vy * cw[0]
    qyw = cw[2] - vx * cw[0]
    cc, ss, cs = c * c, s * s, c * s
    return (cc * qxx + 2.0 * cs * qxy + ss * qyy, -cs * qxx + (cc - ss) * qxy + cs * qyy,
            ss * qxx - 2.0 * cs * qxy + cc * qyy, c * qxw + s * qyw, -s * qxw + c * qyw)
