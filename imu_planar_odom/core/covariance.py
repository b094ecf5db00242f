"""
The Odometry covariance, propagated from the sensor noise and the bias uncertainty.

Algorithms 1 and 3: an error-state covariance, exact for the linearised recursions of
:mod:`imu_planar_odom.core.algorithms` (linearised about the estimated trajectory). Errors are
estimate minus truth; positions in m (odom), heading alpha in rad, velocities in m/s. The
bias-corrected inputs carry

- white accelerometer noise on base_link x and y, standard deviation σ_f, σ_l per sample
  (m/s²; the *long-run* value of :mod:`imu_planar_odom.core.noise`, since merged phone data
  is serially correlated and sums are what matter), and white gyro noise σ_w (rad/s);
- constant bias errors δb_f, δb_l (m/s²) and δb_w (rad/s), the rest window's (or a stop's)
  estimation error, variance = its standard error squared, independent of the noise after it;
- a carried pose error over (x, y, yaw) with covariance P0 (zero at calibration, the pose at
  a stop after a zero-velocity update), optionally correlated with the bias errors (C0) when
  the biases were not estimated afresh.

With u = e^{i·alpha} (complex numbers are planar vectors), T_n = Σ_{k<=n} dt_k and n_k, m_k
the accelerometer and gyro noise of sample k, the linearised errors of Algorithm 1 are::

    δv_n     = Σ_k dt_k·(n_k - δb_f)
    δalpha_n = δalpha_0 + Σ_k dt_k·(m_k - δb_w)
    δr_n     = δr_0 + Σ_m dt_m·(u_m·δv_m + i·v_m·u_m·δalpha_m)

and of Algorithm 3 (body noise ñ = n_f + i·n_l, body bias δb = δb_f + i·δb_l, world
acceleration A = (a_fwd + i·a_left)·u, world velocity V)::

    δV_n     = Σ_k dt_k·(u_k·(ñ_k - δb) + i·A_k·δalpha_k)
    δr_n     = δr_0 + Σ_m dt_m·δV_m

Swapping the order of the sums turns every covariance into a handful of cumulative sums. For
example the accelerometer noise n_k reaches δr_n through dt_k·(U_n - U_{k-1}), U = Σ dt·u,
so its part of cov(δr_n) is σ_f²·(S0·U_n·U_nᵀ - U_n·S1ᵀ - S1·U_nᵀ + S2) with S0 = Σ dt²,
S1 = Σ dt_k²·U_{k-1}, S2 = Σ dt_k²·U_{k-1}·U_{k-1}ᵀ; a bias error δb_f reaches it through
-Σ dt_m·T_m·u_m, a heading error δalpha_0 through i·(r_n - r_0). :class:`ErrorCovariance`
keeps these sums (about 20 floats for Algorithm 1, 40 for Algorithm 3; constant cost per
sample, plain floats) and :func:`error_covariance_batch` forms them with ``np.cumsum``; both
evaluate the same expressions (:func:`_assemble1`, :func:`_assemble3`: every product written
out, no per-sample containers), so they agree to rounding.

The published twist is in base_link: for Algorithm 3 the body velocity e^{-i·alpha}·V, whose
error also carries the heading error, -i·v_body·δalpha. The yaw rate is the bias-corrected
gyro, variance σ_w² + var(δb_w). Algorithms 1 and 2 have no sideways velocity: v_left is
unobserved. A zero-velocity update (:meth:`ErrorCovariance.zupt`) sets the velocity error to
zero (the phone is known to rest) and carries the pose covariance unchanged into the next
segment: the pose estimate is not corrected by it, so its error is what it was.

One term is not noise: the rectangle rule integrates each step with its end values, so the
pose published at stamp t_n is that of about t_n + dt (for instantaneous samples), an error
dt·V along the velocity. Its outer product (dt·V)(dt·V)ᵀ is added to the (x, y) block
(``NoiseModel.timing_samples``, default one sample; a mean-square term, gone at rest and not
carried through a stop). It matters only where the covariance is thin: shortly after a start,
and across the track just after a turn.

The position covariance is not monotone in general: a constant speed error closes a loop
(U returns to 0 after a full turn), and the covariance follows. Driving straight it grows
as T³ (noise) and T⁴ (bias), with distance through the heading terms.

Assumptions, stated: the noise is white at the long-run level (so it is right for sums over
more than a few samples), the bias is constant over the segment, the errors stay small
enough for the linearisation (the heading error well under a radian), the phone lies level,
the rest window ends before the samples that are integrated, and the motion is smooth on the
scale of a sample: a yaw rate that steps between two samples (a simulated track of straights
and arcs) leaves a heading error of up to dt·Δw that no noise term describes.

Checked (``test/test_covariance.py``) against a dense error-state recursion (equal to
rounding), a Monte-Carlo of the recursion itself, and the normalised estimation error
squared of the position on 50 seeded simulations of the ``loop`` (rest window biases, long-run
noise from the same window, :meth:`NoiseModel.from_samples`): the mean NEES at 10 moments
lies in the two-sided 95 % chi-square band (1.48 to 2.59) for Algorithms 1 and 3. Over 1000
seeds it is 1.8 to 2.0 for Algorithm 1, and 2.0 to 2.3 for Algorithm 3, whose rectangle rule
also loses speed in turns (the centripetal acceleration rotated by the heading at the end of
the step); without the perfect-phone error both are 1.8 to 2.0. The old heuristic's mean is
0.1 to 0.6 over the second half of the motion (3 to 20 times too wide in variance).

Algorithm 2 (heading = arg V) keeps the documented heuristic diagonal (an upper bound, not a
filter): with T the time since the segment began::

    var_v   = σ_a²·Σdt² + (se_a·T)²                                 speed, (m/s)²
    var_yaw = min(var_v / max(v², min_speed²), π²)                   rad²
    std_xy  = Σ dt·sqrt(var_v + v²·var_yaw)                          each of x and y, m

(:class:`DiagonalCovariance`, :func:`covariance_batch`; for Algorithm 1 the same heuristic
uses var_yaw = σ_w²·Σdt² + (se_w·T)², kept for the callers that still publish it.)

The Odometry layout (:func:`odometry_covariances`, :func:`fill_odometry_covariance`): the pose
covariance is row-major 6x6 over (x, y, z, roll, pitch, yaw) with the full (x, y, yaw) block;
the twist covariance over (vx, vy, vz, wx, wy, wz) in base_link with the (vx, vy, wz) block.
Unobserved entries (z, roll, pitch, vz, wx, wy; vy for Algorithms 1 and 2; wz for Algorithm 2)
get :data:`UNOBSERVED_VARIANCE`.
"""

from __future__ import annotations

from collections.abc import MutableSequence
import dataclasses
from dataclasses import dataclass
import math

from imu_planar_odom.core.algorithms import BatchResult, fast_frozen_init, PlanarState, running
from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.core.noise import DEFAULT_LAGS, long_run_std, predictive_factor
import numpy as np

#: Variance published for what this odometry does not observe (z, roll, pitch, ...).
UNOBSERVED_VARIANCE = 1e6
ArrayOrFloat = np.ndarray | float
Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float],
                tuple[float, float, float]]
ZERO3: Matrix3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class NoiseModel:
    """
    Noise levels and bias uncertainties, base_link (x forward, y left, z up).

    The first six fields keep their old meaning; the last two default to the forward values.

    :param sigma_a: white noise of a_fwd per sample, m/s² (use the long-run value).
    :param sigma_w: white noise of w_z per sample, rad/s.
    :param se_a: standard error of the a_fwd bias, m/s².
    :param se_w: standard error of the w_z bias, rad/s.
    :param algorithm: 1, 2 or 3.
    :param min_speed: Algorithm 2's heading hold speed, m/s.
    :param sigma_a_left: white noise of a_left per sample, m/s² (``None``: ``sigma_a``).
    :param se_a_left: standard error of the a_left bias, m/s² (``None``: ``se_a``).
    :param timing_samples: the pose's timing error in samples (Algorithms 1 and 3): the
        rectangle rule puts the pose at stamp t_n about one sample ahead, an error of
        dt·V along the velocity; its outer product times this squared is included. 0: off.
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

    @property
    def se_a_max(self) -> float:
        """Return the larger accelerometer bias standard error, m/s² (the heuristic's se_a)."""
        return max(self.se_a, math.sqrt(self.var_b_left))

    @classmethod
    def from_bias(cls, bias: RestBias, algorithm: int, min_speed: float) -> NoiseModel:
        """
        Build the model from a :class:`RestBias` (a rest window, or the estimate after a stop).

        The bias variances are the standard errors the estimate reports (``a_fwd_se``,
        ``a_left_se``, ``w_z_se``). The white noise is the long-run standard deviation when
        the bias carries it (``accel_lr_std``, ``gyro_lr_std``: phone frame, like
        ``accel_std``), else the per-sample ``accel_std``/``gyro_std`` (which under-states
        the noise of merged phone data: see :mod:`imu_planar_odom.core.noise`). Like
        :attr:`RestBias.a_fwd_std`, a_fwd and a_left get the RMS of the phone x and y values.
        """
        lr_a = getattr(bias, 'accel_lr_std', None)
        lr_g = getattr(bias, 'gyro_lr_std', None)
        sigma_a = (math.hypot(lr_a[0], lr_a[1]) / math.sqrt(2.0) if lr_a is not None
                   else bias.a_fwd_std)
        sigma_w = lr_g[2] if lr_g is not None else bias.gyro_std[2]
        return cls(sigma_a=float(sigma_a), sigma_w=float(sigma_w), se_a=bias.a_fwd_se,
                   se_w=bias.w_z_se, algorithm=algorithm, min_speed=min_speed,
                   sigma_a_left=float(sigma_a), se_a_left=bias.a_left_se)

    @classmethod
    def from_variances(cls, sigma_fwd: float, sigma_left: float, sigma_w: float,
                       var_b_fwd: float, var_b_left: float, var_b_w: float, algorithm: int,
                       min_speed: float = 0.01) -> NoiseModel:
        """
        Build the model from explicit values.

        :param sigma_fwd: white (long-run) noise of a_fwd per sample, m/s²; ``sigma_left``
            likewise of a_left.
        :param sigma_w: white noise of w_z per sample, rad/s.
        :param var_b_fwd: variance of the a_fwd bias error, (m/s²)²; ``var_b_left`` of a_left.
        :param var_b_w: variance of the w_z bias error, (rad/s)².
        :param algorithm: 1, 2 or 3.
        :param min_speed: Algorithm 2's heading hold speed, m/s.
        """
        return cls(sigma_a=sigma_fwd, sigma_w=sigma_w, se_a=math.sqrt(var_b_fwd),
                   se_w=math.sqrt(var_b_w), algorithm=algorithm, min_speed=min_speed,
                   sigma_a_left=sigma_left, se_a_left=math.sqrt(var_b_left))

    @classmethod
    def from_samples(cls, a_fwd: np.ndarray, a_left: np.ndarray, w_z: np.ndarray,
                     algorithm: int, min_speed: float = 0.01, lags: int = DEFAULT_LAGS,
                     predictive: bool = True) -> NoiseModel:
        """
        Build the model from the samples of the still window whose means are the biases.

        Each noise is :func:`~imu_planar_odom.core.noise.long_run_std` of its samples and
        each bias standard error that over √n (the variance of a mean of correlated noise).

        :param a_fwd: (n,) forward specific force over the window, m/s² (base_link).
        :param a_left: (n,) leftward specific force, m/s².
        :param w_z: (n,) yaw rate, rad/s.
        :param lags: autocovariance lags of the long-run estimate.
        :param predictive: raise every variance by
            :func:`~imu_planar_odom.core.noise.predictive_factor` (the noise level is itself
            estimated from the window: about 1.1 for 100 samples).
        """
        n = len(a_fwd)
        scale = math.sqrt(predictive_factor(n, lags)) if predictive else 1.0
        s_f, s_l, s_w = (scale * long_run_std(x, lags) for x in (a_fwd, a_left, w_z))
        root = math.sqrt(max(n, 1))
        return cls(sigma_a=s_f, sigma_w=s_w, se_a=s_f / root, se_w=s_w / root,
                   algorithm=algorithm, min_speed=min_speed, sigma_a_left=s_l,
                   se_a_left=s_l / root)


@fast_frozen_init
@dataclass(frozen=True)
class OdometryCovariance:
    """
    The published covariance: pose (x, y, yaw) in odom and twist (v, v_left, yaw rate).

    Fields are floats (one sample) or (N,) arrays (:func:`error_covariance_batch`).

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

    @property
    def var_xy(self) -> ArrayOrFloat:
        """
        Return the larger eigenvalue of the (x, y) block, m².

        Put on both x and y of a diagonal, it bounds the full block (for callers that publish
        one variance for x and y).
        """
        mean, square = self._xy_terms()
        return mean + square ** 0.5

    def var_xy_each(self) -> np.ndarray:
        """
        Return :attr:`var_xy` of every row, each as the property computes it on floats.

        ``float ** 0.5`` per row (numpy's array power may differ in the last bit): for a batch
        that must equal the streaming values bit for bit
        (:meth:`~imu_planar_odom.core.tracker.PlanarTracker.take`).
        """
        mean, square = self._xy_terms()
        square = np.asarray(square, dtype=np.float64)
        return mean + np.fromiter((r ** 0.5 for r in square.tolist()), dtype=np.float64,
                                  count=square.shape[0])

    def _xy_terms(self) -> tuple[ArrayOrFloat, ArrayOrFloat]:
        """Return the mean of the x and y variances and the square of the eigen spread, m²."""
        half = 0.5 * (self.x_x - self.y_y)
        return 0.5 * (self.x_x + self.y_y), half * half + self.x_y * self.x_y

    def pose_matrix(self) -> np.ndarray:
        """Return the (x, y, yaw) covariance, shape (3, 3) or (N, 3, 3)."""
        return _sym3(self.x_x, self.x_y, self.x_yaw, self.y_y, self.y_yaw, self.yaw_yaw)

    def twist_matrix(self) -> np.ndarray:
        """Return the (v, v_left, yaw rate) covariance, shape (3, 3) or (N, 3, 3)."""
        return _sym3(self.v_v, self.v_vl, self.v_w, self.vl_vl, self.vl_w, self.w_w)


#: The fields of :class:`OdometryCovariance`, in order.
COVARIANCE_FIELDS = tuple(f.name for f in dataclasses.fields(OdometryCovariance))


def _sym3(a: ArrayOrFloat, b: ArrayOrFloat, c: ArrayOrFloat, d: ArrayOrFloat,
          e: ArrayOrFloat, f: ArrayOrFloat) -> np.ndarray:
    """Return [[a, b, c], [b, d, e], [c, e, f]] stacked on the last two axes."""
    a, b, c, d, e, f = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                             for v in (a, b, c, d, e, f)))
    return np.stack([np.stack([a, b, c], -1), np.stack([b, d, e], -1),
                     np.stack([c, e, f], -1)], -2)


@dataclass(frozen=True)
class CarriedCovariance:
    """
    What a segment starts from: the pose covariance and its correlation with the biases.

    :param pose: 3x3 covariance over (x, y, yaw) in odom: m², m·rad, rad².
    :param pose_bias: 3x3 cross-covariance of (x, y, yaw) with the bias errors (δb_f, δb_l,
        δb_w): m·m/s², rad·m/s², ... Zero when the segment's biases are estimated afresh
        (independent of everything before).
    """

    pose: Matrix3 = ZERO3
    pose_bias: Matrix3 = ZERO3

    @classmethod
    def from_matrix(cls, pose: np.ndarray, pose_bias: np.ndarray | None = None
                    ) -> CarriedCovariance:
        """Build from (3, 3) arrays (``pose_bias`` default: zero)."""
        def tup(m: np.ndarray) -> Matrix3:
            m = np.asarray(m, dtype=np.float64).reshape(3, 3)
            return tuple(tuple(float(v) for v in row) for row in m)  # type: ignore[return-value]
        return cls(tup(pose), ZERO3 if pose_bias is None else tup(pose_bias))

    @property
    def is_zero(self) -> bool:
        """Return True when nothing is carried (the first segment)."""
        return self.pose == ZERO3 and self.pose_bias == ZERO3


def yaw_rate_variance(model: NoiseModel) -> float:
    """
    Return the variance of the published yaw rate, (rad/s)².

    Algorithms 1 and 3 publish the bias-corrected gyro: its per-sample noise plus the bias
    error. Algorithm 2 differentiates arg V, which the rest window says nothing about.
    """
    if model.algorithm in (1, 3):
        return model.sigma_w ** 2 + model.se_w ** 2
    return UNOBSERVED_VARIANCE


# -- the linear combination shared by both forms -------------------------------------------
#
# Every error component e_i (x, y, yaw, ...) is e_i = a_i·p0 + g_i·δb + noise, with a_i its
# sensitivity to the carried pose error (x, y, yaw) and g_i to the bias errors (δb_f, δb_l,
# δb_w) (the rows listed by :func:`_assemble1` and :func:`_assemble3`), so that
#
#     cov(e_i, e_j) = noise_ij + g_i·z_j + a_i·y_j,   z_j = B·g_j + C0ᵀ·a_j,
#                                                     y_j = P0·a_j + C0·g_j,
#
# B = diag(var δb). The assembly writes these dot products out term by term, in the order of
# the general sum, leaving out only the products with the rows' structural zeros (and the C0
# and P0 terms when those are zero): the same numbers, for floats (one sample, the per-sample
# path of the node) and (N,) arrays (the batch) alike, without dictionaries or tuples.

Vec3 = tuple[ArrayOrFloat, ArrayOrFloat, ArrayOrFloat]


class _Start:
    """The constant part of a segment: noise, bias variances and the carried covariance."""

    __slots__ = ('sf2', 'sl2', 'sw2', 'b', 'p0', 'c0', 'zero_p0', 'zero_c0', 'tk2', 'p0f',
                 'c0f', 'carries', 'sfl', 'w_w')

    def __init__(self, model: NoiseModel, carried: CarriedCovariance) -> None:
        """Take the squares once, and flatten the carried matrices row by row."""
        self.sf2 = model.sigma_fwd ** 2
        self.sl2 = model.sigma_left ** 2
        self.sw2 = model.sigma_w ** 2
        self.b = (model.var_b_fwd, model.var_b_left, model.var_b_w)
        self.tk2 = model.timing_samples ** 2
        self.p0 = carried.pose
        self.c0 = carried.pose_bias
        self.zero_p0 = carried.pose == ZERO3
        self.zero_c0 = carried.pose_bias == ZERO3
        #: P0 and C0 as nine floats each: (m00, m01, m02, m10, ..., m22).
        self.p0f = tuple(float(v) for row in carried.pose for v in row)
        self.c0f = tuple(float(v) for row in carried.pose_bias for v in row)
        #: Whether the a_i·y_j terms are there (something is carried).
        self.carries = not (self.zero_p0 and self.zero_c0)
        #: σf² - σl², the rotated accelerometer noise's cross term (Algorithm 3).
        self.sfl = self.sf2 - self.sl2
        #: The published yaw rate's variance: the gyro noise and its bias error.
        self.w_w = self.sw2 + self.b[2]


def _carry(start: _Start, rows: dict[str, tuple[Vec3, Vec3]]) -> Matrix3:
    """Return cov((x, y, yaw), (δb_f, δb_l, δb_w)) at the current sample: A·C0 + G·B."""
    c0, b = start.c0, start.b
    out = []
    for k in ('x', 'y', 'yaw'):
        a, g = rows[k]
        out.append(tuple(_last(a[0] * c0[0][m] + a[1] * c0[1][m] + a[2] * c0[2][m]
                               + g[m] * b[m]) for m in range(3)))
    return tuple(out)  # type: ignore[return-value]


def _pose_tuple(cov: OdometryCovariance, index: int, txx: float = 0.0, txy: float = 0.0,
                tyy: float = 0.0) -> Matrix3:
    """Return the (x, y, yaw) block of one sample (``index`` of arrays) less a timing term."""
    def pick(v: ArrayOrFloat) -> float:
        return float(v[index]) if isinstance(v, np.ndarray) and v.ndim else float(v)
    xx, xy, yy = pick(cov.x_x) - txx, pick(cov.x_y) - txy, pick(cov.y_y) - tyy
    xa, ya, aa = pick(cov.x_yaw), pick(cov.y_yaw), pick(cov.yaw_yaw)
    return ((xx, xy, xa), (xy, yy, ya), (xa, ya, aa))


def _last(value: ArrayOrFloat) -> float:
    """Return a float, or the last element of an array (the end of a batch segment)."""
    if isinstance(value, np.ndarray):
        return float(value.reshape(-1)[-1])
    return float(value)


class _Sums1:
    """Running sums of Algorithm 1 (floats streaming, arrays in batch); see _assemble1."""

    __slots__ = ('t', 's0', 'ux', 'uy', 's1x', 's1y', 's2xx', 's2xy', 's2yy', 'wx', 'wy',
                 'r1x', 'r1y', 'r2xx', 'r2xy', 'r2yy', 'px', 'py', 'qx', 'qy', 'ht', 'vx', 'vy')

    def __init__(self) -> None:
        """Start every sum at zero."""
        for k in self.__slots__:
            setattr(self, k, 0.0)


def _timing(s: _Sums1 | _Sums3, st: _Start
            ) -> tuple[ArrayOrFloat, ArrayOrFloat, ArrayOrFloat]:
    """
    Return the timing term k²·(dt·V)(dt·V)ᵀ as (xx, xy, yy), m², of the current sample.

    dt is the last time step that integrated something (a gap's dt = 0 is skipped).
    """
    kx, ky = s.ht * s.vx, s.ht * s.vy
    k2 = st.tk2
    return k2 * kx * kx, k2 * kx * ky, k2 * ky * ky


def _pose_rows1(s: _Sums1) -> dict[str, tuple[Vec3, Vec3]]:
    """
    Return the Algorithm 1 pose rows: per component (x, y, yaw), its (a, g).

    a: sensitivity to the carried pose error (x, y, yaw); g: to the bias errors (δb_f, δb_l,
    δb_w). With W = r - r_0, P = Σ dt·T·u and Q = Σ dt·T·v·u (:func:`_assemble1`).
    """
    return {
        'x': ((1.0, 0.0, -s.wy), (-s.px, 0.0, s.qy)),
        'y': ((0.0, 1.0, s.wx), (-s.py, 0.0, -s.qx)),
        'yaw': ((0.0, 0.0, 1.0), (0.0, 0.0, -s.t)),
    }


def _assemble1(s: _Sums1, st: _Start) -> OdometryCovariance:
    """
    Return the Algorithm 1 covariance from its sums (floats or arrays alike).

    Components: x, y, yaw of the pose; v the forward speed. Sums, with U = Σ dt·u and
    W = Σ dt·v·u (= r - r_0): S0 = Σ dt², S1 = Σ dt²·U_prev, S2 = Σ dt²·U_prev·U_prevᵀ,
    R1 and R2 likewise of W, P = Σ dt·T·u, Q = Σ dt·T·v·u. Rows (a; g), as
    :func:`_pose_rows1`: x (1, 0, -Wy; -Px, 0, Qy), y (0, 1, Wx; -Py, 0, -Qx),
    yaw (0, 0, 1; 0, 0, -T).
    """
    sf2, sw2 = st.sf2, st.sw2
    b0, _, b2 = st.b
    t, s0, ux, uy, wx, wy = s.t, s.s0, s.ux, s.uy, s.wx, s.wy
    s1x, s1y, r1x, r1y = s.s1x, s.s1y, s.r1x, s.r1y
    px, py, qx, qy = s.px, s.py, s.qx, s.qy
    # Accelerometer noise through U_n - U_{k-1}; gyro noise through i·(W_n - W_{k-1}).
    a_xx = s0 * ux * ux - 2.0 * ux * s1x + s.s2xx
    a_xy = s0 * ux * uy - ux * s1y - s1x * uy + s.s2xy
    a_yy = s0 * uy * uy - 2.0 * uy * s1y + s.s2yy
    g_xx = s0 * wx * wx - 2.0 * wx * r1x + s.r2xx
    g_xy = s0 * wx * wy - wx * r1y - r1x * wy + s.r2xy
    g_yy = s0 * wy * wy - 2.0 * wy * r1y + s.r2yy
    # z_j = B·g_j (+ C0ᵀ·a_j), components δb_f and δb_w (no row has a δb_l part).
    # The white noise of the heading terms.
    x_yaw = -sw2 * (s0 * wy - r1y)
    y_yaw = sw2 * (s0 * wx - r1x)
    zx0, zx2 = -px * b0, qy * b2
    zy0, zy2 = -py * b0, -qx * b2
    za2 = -t * b2  # z_yaw's first component is zero unless C0 is carried
    if not st.zero_c0:
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = st.c0f
        zx0 = zx0 + c00 - wy * c20
        zx2 = zx2 + c02 - wy * c22
        zy0 = zy0 + c10 + wx * c20
        zy2 = zy2 + c12 + wx * c22
        za2 = za2 + c22
        x_yaw = x_yaw - px * c20
        y_yaw = y_yaw - py * c20
    # The white noise, then g_i·z_j.
    x_x = sf2 * a_xx + sw2 * g_yy - px * zx0 + qy * zx2
    x_y = sf2 * a_xy - sw2 * g_xy - px * zy0 + qy * zy2
    y_y = sf2 * a_yy + sw2 * g_xx - py * zy0 - qx * zy2
    x_yaw = x_yaw + qy * za2
    y_yaw = y_yaw - qx * za2
    yaw_yaw = sw2 * s0 - t * za2
    if st.carries:
        # y_j = P0·a_j (+ C0·g_j), then a_i·y_j.
        p00, p01, p02, p10, p11, p12, p20, p21, p22 = st.p0f
        yx0, yx2 = p00 - p02 * wy, p20 - p22 * wy
        yy0, yy1, yy2 = p01 + p02 * wx, p11 + p12 * wx, p21 + p22 * wx
        ya0, ya1, ya2 = p02, p12, p22
        if not st.zero_c0:
            yx0 = yx0 - c00 * px + c02 * qy
            yx2 = yx2 - c20 * px + c22 * qy
            yy0 = yy0 - c00 * py - c02 * qx
            yy1 = yy1 - c10 * py - c12 * qx
            yy2 = yy2 - c20 * py - c22 * qx
            ya0 = ya0 - c02 * t
            ya1 = ya1 - c12 * t
            ya2 = ya2 - c22 * t
        x_x = x_x + yx0 - wy * yx2
        x_y = x_y + yy0 - wy * yy2
        y_y = y_y + yy1 + wx * yy2
        x_yaw = x_yaw + ya0 - wy * ya2
        y_yaw = y_yaw + ya1 + wx * ya2
        yaw_yaw = yaw_yaw + ya2
    # The timing term (:func:`_timing`).
    k2, ht = st.tk2, s.ht
    kx, ky = ht * s.vx, ht * s.vy
    return OdometryCovariance(
        x_x + k2 * kx * kx, x_y + k2 * kx * ky, y_y + k2 * ky * ky, x_yaw, y_yaw, yaw_yaw,
        sf2 * s0 + b0 * t * t, 0.0, UNOBSERVED_VARIANCE, 0.0, 0.0, st.w_w)


class _Sums3:
    """Running sums of Algorithm 3 (floats streaming, arrays in batch); see _assemble3."""

    __slots__ = ('t', 's0', 'cx', 'cy', 'dx', 'dy', 'ux', 'uy', 'px', 'py', 'kx', 'ky',
                 'lx', 'ly', 'zc0', 'zs0', 's1t', 'zc1', 'zs1', 's2t', 'zc2', 'zs2',
                 'sax', 'say', 'sbx', 'sby', 'saaxx', 'saaxy', 'saayy', 'sabxx', 'sabxy',
                 'sabyx', 'sabyy', 'sbbxx', 'sbbxy', 'sbbyy', 'h', 'dcx', 'dcy', 'vx', 'vy',
                 'cos', 'sin', 'ht')

    def __init__(self) -> None:
        """Start every sum at zero (heading 0)."""
        for k in self.__slots__:
            setattr(self, k, 0.0)
        self.cos = 1.0


def _pose_rows3(s: _Sums3) -> dict[str, tuple[Vec3, Vec3]]:
    """
    Return the Algorithm 3 pose rows: per component (x, y, yaw), its (a, g).

    a: sensitivity to the carried pose error (x, y, yaw); g: to the bias errors (δb_f, δb_l,
    δb_w). With D = Σ dt·C, P = Σ dt·U and L = Σ dt·K (:func:`_assemble3`).
    """
    return {
        'x': ((1.0, 0.0, -s.dy), (-s.px, s.py, s.ly)),
        'y': ((0.0, 1.0, s.dx), (-s.py, -s.px, -s.lx)),
        'yaw': ((0.0, 0.0, 1.0), (0.0, 0.0, -s.t)),
    }


def _assemble3(s: _Sums3, st: _Start) -> OdometryCovariance:
    """
    Return the Algorithm 3 covariance from its sums (floats or arrays alike).

    Components: x, y, yaw, the world velocity Vx, Vy and the published yaw rate w. With
    C = V - V_0 (= Σ dt·A), D = Σ dt·C, U = Σ dt·u, P = Σ dt·U, K = Σ T·ΔC, L = Σ dt·K;
    the accelerometer noise rotated into odom summed with weights dt²·{1, T_prev, T_prev²}
    (zc*, zs*: the cos², cos·sin parts); the gyro noise through a = C_prev and
    b = D_prev - T_prev·C_prev (sa, sb, saa, sab, sbb: Σ dt² times a, b and their products).
    Rows (a; g): x (1, 0, -Dy; -Px, Py, Ly), y (0, 1, Dx; -Py, -Px, -Lx), yaw (0, 0, 1;
    0, 0, -T), Vx (0, 0, -Cy; -Ux, Uy, Ky), Vy (0, 0, Cx; -Uy, -Ux, -Kx), w (0, 0, 0;
    0, 0, -1); the first three are :func:`_pose_rows3`.
    """
    sf2, sl2, sw2, sfl = st.sf2, st.sl2, st.sw2, st.sfl
    b0, b1, b2 = st.b
    t, s0, h = s.t, s.s0, s.h
    cx, cy, dx, dy = s.cx, s.cy, s.dx, s.dy
    ux, uy, px, py, kx, ky, lx, ly = s.ux, s.uy, s.px, s.py, s.kx, s.ky, s.lx, s.ly
    # Σ w·dt²·R·diag(σf², σl²)·Rᵀ as (xx, xy, yy) for the weights w = 1, T_prev, T_prev².
    zc, rest = s.zc0, s0 - s.zc0
    z0xx, z0xy, z0yy = sf2 * zc + sl2 * rest, sfl * s.zs0, sf2 * rest + sl2 * zc
    zc, rest = s.zc1, s.s1t - s.zc1
    z1xx, z1xy, z1yy = sf2 * zc + sl2 * rest, sfl * s.zs1, sf2 * rest + sl2 * zc
    zc, rest = s.zc2, s.s2t - s.zc2
    z2xx, z2xy, z2yy = sf2 * zc + sl2 * rest, sfl * s.zs2, sf2 * rest + sl2 * zc
    t2, two_t = t * t, 2.0 * t
    sax, say, sbx, sby = s.sax, s.say, s.sbx, s.sby
    saaxx, saaxy, saayy = s.saaxx, s.saaxy, s.saayy
    # Σ dt²·(D - T·a - b)(D - T·a - b)ᵀ and Σ dt²·(C - a)(C - a)ᵀ, a = C_prev, b = E_prev.
    grr_xx = (s0 * dx * dx + t2 * saaxx + s.sbbxx - two_t * dx * sax - 2.0 * dx * sbx
              + two_t * s.sabxx)
    grr_xy = (s0 * dx * dy + t2 * saaxy + s.sbbxy - t * (dx * say + sax * dy)
              - (dx * sby + sbx * dy) + t * (s.sabxy + s.sabyx))
    grr_yy = (s0 * dy * dy + t2 * saayy + s.sbbyy - two_t * dy * say - 2.0 * dy * sby
              + two_t * s.sabyy)
    gvv_xx = s0 * cx * cx - 2.0 * cx * sax + saaxx
    gvv_xy = s0 * cx * cy - cx * say - sax * cy + saaxy
    gvv_yy = s0 * cy * cy - 2.0 * cy * say + saayy
    # The white noise of the heading terms.
    x_yaw = -sw2 * (s0 * dy - t * say - sby)
    y_yaw = sw2 * (s0 * dx - t * sax - sbx)
    # z_j = B·g_j (+ C0ᵀ·a_j); z_yaw's first two components are zero unless C0 is carried,
    # w's is (0, 0, -var δb_w) whatever is carried (a_w = 0).
    zx0, zx1, zx2 = -px * b0, py * b1, ly * b2
    zy0, zy1, zy2 = -py * b0, -px * b1, -lx * b2
    za2 = -t * b2
    zvx0, zvx1, zvx2 = -ux * b0, uy * b1, ky * b2
    zvy0, zvy1, zvy2 = -uy * b0, -ux * b1, -kx * b2
    zero_c0 = st.zero_c0
    if not zero_c0:
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = st.c0f
        zx0, zx1, zx2 = zx0 + c00 - dy * c20, zx1 + c01 - dy * c21, zx2 + c02 - dy * c22
        zy0, zy1, zy2 = zy0 + c10 + dx * c20, zy1 + c11 + dx * c21, zy2 + c12 + dx * c22
        za2 = za2 + c22
        zvx0, zvx1, zvx2 = zvx0 - cy * c20, zvx1 - cy * c21, zvx2 - cy * c22
        zvy0, zvy1, zvy2 = zvy0 + cx * c20, zvy1 + cx * c21, zvy2 + cx * c22
        x_yaw = x_yaw - px * c20 + py * c21
        y_yaw = y_yaw - py * c20 - px * c21
    # The white noise (J·X·Jᵀ = [[X_yy, -X_xy], [-X_xy, X_xx]] for the i· of the heading
    # error), then g_i·z_j.
    x_x = (t2 * z0xx - two_t * z1xx + z2xx + sw2 * grr_yy
           - px * zx0 + py * zx1 + ly * zx2)
    x_y = (t2 * z0xy - two_t * z1xy + z2xy - sw2 * grr_xy
           - px * zy0 + py * zy1 + ly * zy2)
    y_y = (t2 * z0yy - two_t * z1yy + z2yy + sw2 * grr_xx
           - py * zy0 - px * zy1 - lx * zy2)
    x_yaw = x_yaw + ly * za2
    y_yaw = y_yaw - lx * za2
    aa = sw2 * s0 - t * za2
    avx = -sw2 * (s0 * cy - say) - t * zvx2
    avy = sw2 * (s0 * cx - sax) - t * zvy2
    vxvx = z0xx + sw2 * gvv_yy - ux * zvx0 + uy * zvx1 + ky * zvx2
    vxvy = z0xy - sw2 * gvv_xy - ux * zvy0 + uy * zvy1 + ky * zvy2
    vyvy = z0yy + sw2 * gvv_xx - uy * zvy0 - ux * zvy1 - kx * zvy2
    # The current sample's gyro noise m_n is in the published rate and in the state.
    aw = sw2 * h + t * b2
    vxw = -sw2 * h * s.dcy - ky * b2
    vyw = sw2 * h * s.dcx + kx * b2
    if st.carries:
        # y_j = P0·a_j (+ C0·g_j), then a_i·y_j.
        p00, p01, p02, p10, p11, p12, p20, p21, p22 = st.p0f
        yx0, yx2 = p00 - p02 * dy, p20 - p22 * dy
        yy0, yy1, yy2 = p01 + p02 * dx, p11 + p12 * dx, p21 + p22 * dx
        ya0, ya1, ya2 = p02, p12, p22
        yvx2, yvy2 = -p22 * cy, p22 * cx
        if not zero_c0:
            yx0 = yx0 - c00 * px + c01 * py + c02 * ly
            yx2 = yx2 - c20 * px + c21 * py + c22 * ly
            yy0 = yy0 - c00 * py - c01 * px - c02 * lx
            yy1 = yy1 - c10 * py - c11 * px - c12 * lx
            yy2 = yy2 - c20 * py - c21 * px - c22 * lx
            ya0, ya1, ya2 = ya0 - c02 * t, ya1 - c12 * t, ya2 - c22 * t
            yvx2 = yvx2 - c20 * ux + c21 * uy + c22 * ky
            yvy2 = yvy2 - c20 * uy - c21 * ux - c22 * kx
            # y_w = -C0·(0, 0, 1): only its yaw component meets a nonzero a_i.
            aw = aw - c22
            vxw = vxw + cy * c22
            vyw = vyw - cx * c22
        x_x = x_x + yx0 - dy * yx2
        x_y = x_y + yy0 - dy * yy2
        y_y = y_y + yy1 + dx * yy2
        x_yaw = x_yaw + ya0 - dy * ya2
        y_yaw = y_yaw + ya1 + dx * ya2
        aa = aa + ya2
        avx = avx + yvx2
        avy = avy + yvy2
        vxvx = vxvx - cy * yvx2
        vxvy = vxvy - cy * yvy2
        vyvy = vyvy + cx * yvy2
    # Body velocity e^{-i·alpha}·V: its error is R(-alpha)·(δV - i·V·δalpha).
    vx, vy, cos, sin = s.vx, s.vy, s.cos, s.sin
    qxx = vxvx + 2.0 * vy * avx + vy * vy * aa
    qxy = vxvy - vx * avx + vy * avy - vx * vy * aa
    qyy = vyvy - 2.0 * vx * avy + vx * vx * aa
    qxw = vxw + vy * aw
    qyw = vyw - vx * aw
    cc, ss, cs = cos * cos, sin * sin, cos * sin
    # The timing term (:func:`_timing`).
    k2, ht = st.tk2, s.ht
    tx, ty = ht * vx, ht * vy
    return OdometryCovariance(
        x_x + k2 * tx * tx, x_y + k2 * tx * ty, y_y + k2 * ty * ty, x_yaw, y_yaw, aa,
        cc * qxx + 2.0 * cs * qxy + ss * qyy, -cs * qxx + (cc - ss) * qxy + cs * qyy,
        ss * qxx - 2.0 * cs * qxy + cc * qyy, cos * qxw + sin * qyw, -sin * qxw + cos * qyw,
        st.w_w)


class ErrorCovariance:
    """
    Streaming covariance of one pipeline: one :meth:`step` per integrated sample.

    Algorithms 1 and 3 propagate the error-state covariance of the module docstring with
    running sums (constant cost, plain floats); Algorithm 2 runs the documented heuristic.
    """

    def __init__(self, model: NoiseModel, start: PlanarState | None = None,
                 carried: CarriedCovariance | None = None) -> None:
        """
        Start a segment at ``start`` (default: at rest), whose velocity is known exactly.

        :param model: noise and bias variances of the segment.
        :param carried: the pose covariance (and its correlation with the biases) at the
            start; default zero (the calibration defines the origin and the heading).
        """
        self._begin(model, carried or CarriedCovariance(), start or PlanarState())

    def _begin(self, model: NoiseModel, carried: CarriedCovariance, start: PlanarState) -> None:
        """Reset the sums for a new segment."""
        if model.algorithm not in (1, 2, 3):
            raise ValueError(f'algorithm must be 1, 2 or 3, got {model.algorithm!r}')
        self.model = model
        self._carried = carried
        self._st = _Start(model, carried)
        c, s = math.cos(start.yaw), math.sin(start.yaw)
        self._v0 = (start.v * c - start.v_left * s, start.v * s + start.v_left * c)
        self._s1 = _Sums1()
        self._s3 = _Sums3()
        self._s3.cos, self._s3.sin = c, s
        self._heuristic = DiagonalCovariance(model)
        self._alg = model.algorithm
        #: Whether Algorithm 1 or 3 has integrated a sample since the segment began.
        self._moved = False
        self.current = self._at_rest()

    def _at_rest(self) -> OdometryCovariance:
        """Return the covariance at the segment start: carried pose, exact zero velocity."""
        p = self._carried.pose
        m = self.model
        w = yaw_rate_variance(m)
        lateral = 0.0 if m.algorithm == 3 else UNOBSERVED_VARIANCE
        if m.algorithm == 2:
            big = max(p[0][0], p[1][1])
            return OdometryCovariance(big, 0.0, big, 0.0, 0.0, p[2][2], 0.0, 0.0, lateral, 0.0,
                                      0.0, w)
        return OdometryCovariance(p[0][0], p[0][1], p[1][1], p[0][2], p[1][2], p[2][2], 0.0,
                                  0.0, lateral, 0.0, 0.0, w)

    def step(self, dt: float, state: PlanarState) -> OdometryCovariance:
        """
        Advance by one integrated sample.

        :param dt: the sample's time step, s (0 at a gap: nothing is integrated).
        :param state: the algorithm's state after the sample (pose, v, v_left; odom/base_link).
        :returns: the covariance after the sample (also kept as :attr:`current`).
        """
        alg = self._alg
        if alg == 1:
            cov = self._step1(dt, state)
        elif alg == 3:
            cov = self._step3(dt, state)
        else:
            var_xy, var_yaw, var_v = self._heuristic.step(dt, state.v)
            p = self._carried.pose
            big = var_xy + max(p[0][0], p[1][1])
            cov = OdometryCovariance(big, 0.0, big, 0.0, 0.0,
                                     min(var_yaw + p[2][2], math.pi ** 2), var_v, 0.0,
                                     UNOBSERVED_VARIANCE, 0.0, 0.0, UNOBSERVED_VARIANCE)
        self.current = cov
        return cov

    def _step1(self, h: float, state: PlanarState) -> OdometryCovariance:
        """Update the Algorithm 1 sums with one sample and assemble."""
        s = self._s1
        yaw, v = state.yaw, state.v
        c, sn = math.cos(yaw), math.sin(yaw)
        hh = h * h
        ux, uy, wx, wy = s.ux, s.uy, s.wx, s.wy  # U_{n-1}, W_{n-1}
        s.t = t = s.t + h
        s.s0 += hh
        hux, huy = hh * ux, hh * uy
        s.s1x += hux
        s.s1y += huy
        s.s2xx += hux * ux
        s.s2xy += hux * uy
        s.s2yy += huy * uy
        hwx, hwy = hh * wx, hh * wy
        s.r1x += hwx
        s.r1y += hwy
        s.r2xx += hwx * wx
        s.r2xy += hwx * wy
        s.r2yy += hwy * wy
        hv = h * v
        s.ux = ux + h * c
        s.uy = uy + h * sn
        s.wx = wx + hv * c
        s.wy = wy + hv * sn
        ht = h * t
        htv = ht * v
        s.px += ht * c
        s.py += ht * sn
        s.qx += htv * c
        s.qy += htv * sn
        s.vx, s.vy = v * c, v * sn
        if h > 0.0:
            s.ht = h
        self._moved = True
        return _assemble1(s, self._st)

    def step_many(self, dt: np.ndarray, v: np.ndarray, c: np.ndarray, sn: np.ndarray
                  ) -> OdometryCovariance:
        """
        Advance by several integrated samples of Algorithm 1: :meth:`step` for each, as arrays.

        :param dt: (K,) time steps, s, all > 0.
        :param v: (K,) speed after each sample, m/s.
        :param c: (K,) ``math.cos`` of the yaw after each sample; ``sn`` its sine.
        :returns: the covariance after each sample (fields of shape (K,)), bit for bit what
            :meth:`step` returns one at a time; :attr:`current` is the last one.
        """
        if self._alg != 1:
            raise ValueError('step_many runs Algorithm 1 only')
        s = self._s1
        h = dt
        hh = h * h
        t = running(s.t, h)
        ux, uy = running(s.ux, h * c), running(s.uy, h * sn)
        hv = h * v
        wx, wy = running(s.wx, hv * c), running(s.wy, hv * sn)
        ux0, uy0 = np.concatenate([[s.ux], ux[:-1]]), np.concatenate([[s.uy], uy[:-1]])
        wx0, wy0 = np.concatenate([[s.wx], wx[:-1]]), np.concatenate([[s.wy], wy[:-1]])
        hux, huy, hwx, hwy = hh * ux0, hh * uy0, hh * wx0, hh * wy0
        ht = h * t
        htv = ht * v
        out = _Sums1()
        out.t, out.ux, out.uy, out.wx, out.wy = t, ux, uy, wx, wy
        out.s0 = running(s.s0, hh)
        out.s1x, out.s1y = running(s.s1x, hux), running(s.s1y, huy)
        out.s2xx, out.s2xy = running(s.s2xx, hux * ux0), running(s.s2xy, hux * uy0)
        out.s2yy = running(s.s2yy, huy * uy0)
        out.r1x, out.r1y = running(s.r1x, hwx), running(s.r1y, hwy)
        out.r2xx, out.r2xy = running(s.r2xx, hwx * wx0), running(s.r2xy, hwx * wy0)
        out.r2yy = running(s.r2yy, hwy * wy0)
        out.px, out.py = running(s.px, ht * c), running(s.py, ht * sn)
        out.qx, out.qy = running(s.qx, htv * c), running(s.qy, htv * sn)
        out.vx, out.vy, out.ht = v * c, v * sn, h
        cov = _assemble1(out, self._st)
        k = h.shape[0]
        cov = OdometryCovariance(*(np.broadcast_to(np.asarray(getattr(cov, f), np.float64),
                                                   (k,)) for f in COVARIANCE_FIELDS))
        for name in _Sums1.__slots__:
            setattr(s, name, float(getattr(out, name)[-1]))
        self._moved = True
        self.current = OdometryCovariance(*(float(getattr(cov, f)[-1])
                                            for f in COVARIANCE_FIELDS))
        return cov

    def _step3(self, h: float, state: PlanarState) -> OdometryCovariance:
        """Update the Algorithm 3 sums with one sample and assemble."""
        s = self._s3
        yaw, v, vl = state.yaw, state.v, state.v_left
        c, sn = math.cos(yaw), math.sin(yaw)
        vx = v * c - vl * sn
        vy = v * sn + vl * c
        v0x, v0y = self._v0
        cx, cy = vx - v0x, vy - v0y
        ax, ay = s.cx, s.cy  # a = C_{n-1}
        tp = s.t  # T_{n-1}
        bx, by = s.dx - tp * ax, s.dy - tp * ay  # b = D_{n-1} - T_{n-1}·C_{n-1}
        hh = h * h
        s.t = t = tp + h
        s.s0 += hh
        cc, cs = c * c, c * sn
        w1 = hh * tp
        w2 = w1 * tp
        s.zc0 += hh * cc
        s.zs0 += hh * cs
        s.s1t += w1
        s.zc1 += w1 * cc
        s.zs1 += w1 * cs
        s.s2t += w2
        s.zc2 += w2 * cc
        s.zs2 += w2 * cs
        hax, hay, hbx, hby = hh * ax, hh * ay, hh * bx, hh * by
        s.sax += hax
        s.say += hay
        s.sbx += hbx
        s.sby += hby
        s.saaxx += hax * ax
        s.saaxy += hax * ay
        s.saayy += hay * ay
        s.sabxx += hax * bx
        s.sabxy += hax * by
        s.sabyx += hay * bx
        s.sabyy += hay * by
        s.sbbxx += hbx * bx
        s.sbbxy += hbx * by
        s.sbbyy += hby * by
        dcx, dcy = cx - ax, cy - ay
        s.cx, s.cy = cx, cy
        s.dx += h * cx
        s.dy += h * cy
        s.ux = ux = s.ux + h * c
        s.uy = uy = s.uy + h * sn
        s.px += h * ux
        s.py += h * uy
        s.kx = kx = s.kx + t * dcx
        s.ky = ky = s.ky + t * dcy
        s.lx += h * kx
        s.ly += h * ky
        s.h, s.dcx, s.dcy = h, dcx, dcy
        s.vx, s.vy, s.cos, s.sin = vx, vy, c, sn
        if h > 0.0:
            s.ht = h
        self._moved = True
        return _assemble3(s, self._st)

    def carried(self) -> CarriedCovariance:
        """
        Return what a segment starting now would carry.

        That is the current pose covariance (without the timing term, which goes with the
        motion) and, for Algorithms 1 and 3, its cross-covariance with the bias errors.
        """
        cur = self.current
        cross = self._carried.pose_bias
        txx = txy = tyy = 0.0
        if self._moved:
            s1, s3 = self._s1, self._s3
            one = self._alg == 1
            cross = _carry(self._st, _pose_rows1(s1) if one else _pose_rows3(s3))
            # The timing error goes with the motion: it is not carried.
            txx, txy, tyy = _timing(s1 if one else s3, self._st)
        return CarriedCovariance(_pose_tuple(cur, -1, txx, txy, tyy), cross)

    def zupt(self, model: NoiseModel | None = None) -> OdometryCovariance:
        """
        Apply a zero-velocity update: the velocity error is zero, the pose covariance carries.

        :param model: the noise and bias variances from now on, for biases estimated afresh
            over the stop (their errors independent of the past). ``None`` keeps the current
            biases: their errors, and their correlation with the pose error, carry over.
        :returns: the covariance at rest (also :attr:`current`).
        """
        keep = model is None
        carried = self.carried()
        if not keep:
            carried = CarriedCovariance(carried.pose, ZERO3)
        self._begin(self.model if keep else model, carried, PlanarState())
        return self.current


def _prev(x: np.ndarray) -> np.ndarray:
    """Return ``x`` shifted by one sample, starting at 0 (the value before each sample)."""
    out = np.empty_like(x)
    if x.shape[0]:
        out[0] = 0.0
        out[1:] = x[:-1]
    return out


def _filled(dt: np.ndarray) -> np.ndarray:
    """Return ``dt`` with each zero (a gap) replaced by the last positive step before it."""
    if dt.size == 0:
        return dt
    return dt[np.maximum.accumulate(np.where(dt > 0.0, np.arange(dt.shape[0]), 0))]


def _batch1(dt: np.ndarray, out: BatchResult, st: _Start
            ) -> tuple[OdometryCovariance, dict, _Sums1]:
    """Form the Algorithm 1 sums with cumulative sums and assemble (one row per sample)."""
    c, sn = np.cos(out.yaw), np.sin(out.yaw)
    v = np.asarray(out.v, dtype=np.float64)
    hh = dt * dt
    s = _Sums1()
    s.t = t = np.cumsum(dt)
    s.s0 = np.cumsum(hh)
    s.ux, s.uy = np.cumsum(dt * c), np.cumsum(dt * sn)
    s.wx, s.wy = np.cumsum(dt * v * c), np.cumsum(dt * v * sn)
    ux, uy, wx, wy = _prev(s.ux), _prev(s.uy), _prev(s.wx), _prev(s.wy)
    s.s1x, s.s1y = np.cumsum(hh * ux), np.cumsum(hh * uy)
    s.s2xx, s.s2xy, s.s2yy = (np.cumsum(hh * ux * ux), np.cumsum(hh * ux * uy),
                              np.cumsum(hh * uy * uy))
    s.r1x, s.r1y = np.cumsum(hh * wx), np.cumsum(hh * wy)
    s.r2xx, s.r2xy, s.r2yy = (np.cumsum(hh * wx * wx), np.cumsum(hh * wx * wy),
                              np.cumsum(hh * wy * wy))
    ht = dt * t
    s.px, s.py = np.cumsum(ht * c), np.cumsum(ht * sn)
    s.qx, s.qy = np.cumsum(ht * v * c), np.cumsum(ht * v * sn)
    s.ht, s.vx, s.vy = _filled(dt), v * c, v * sn
    return _assemble1(s, st), _pose_rows1(s), s


def _batch3(dt: np.ndarray, out: BatchResult, st: _Start, v0: tuple[float, float]
            ) -> tuple[OdometryCovariance, dict, _Sums3]:
    """Form the Algorithm 3 sums with cumulative sums and assemble (one row per sample)."""
    c, sn = np.cos(out.yaw), np.sin(out.yaw)
    v = np.asarray(out.v, dtype=np.float64)
    vl = np.zeros_like(v) if out.v_left is None else np.asarray(out.v_left, dtype=np.float64)
    s = _Sums3()
    vx, vy = v * c - vl * sn, v * sn + vl * c
    s.cx, s.cy = cx, cy = vx - v0[0], vy - v0[1]
    ax, ay = _prev(cx), _prev(cy)
    s.t = t = np.cumsum(dt)
    tp = _prev(t)
    s.dx, s.dy = np.cumsum(dt * cx), np.cumsum(dt * cy)
    bx, by = _prev(s.dx) - tp * ax, _prev(s.dy) - tp * ay
    hh = dt * dt
    s.s0 = np.cumsum(hh)
    cc, cs = c * c, c * sn
    w1, w2 = hh * tp, hh * tp * tp
    s.zc0, s.zs0 = np.cumsum(hh * cc), np.cumsum(hh * cs)
    s.s1t, s.zc1, s.zs1 = np.cumsum(w1), np.cumsum(w1 * cc), np.cumsum(w1 * cs)
    s.s2t, s.zc2, s.zs2 = np.cumsum(w2), np.cumsum(w2 * cc), np.cumsum(w2 * cs)
    s.sax, s.say, s.sbx, s.sby = (np.cumsum(hh * ax), np.cumsum(hh * ay), np.cumsum(hh * bx),
                                  np.cumsum(hh * by))
    s.saaxx, s.saaxy, s.saayy = (np.cumsum(hh * ax * ax), np.cumsum(hh * ax * ay),
                                 np.cumsum(hh * ay * ay))
    s.sabxx, s.sabxy = np.cumsum(hh * ax * bx), np.cumsum(hh * ax * by)
    s.sabyx, s.sabyy = np.cumsum(hh * ay * bx), np.cumsum(hh * ay * by)
    s.sbbxx, s.sbbxy, s.sbbyy = (np.cumsum(hh * bx * bx), np.cumsum(hh * bx * by),
                                 np.cumsum(hh * by * by))
    dcx, dcy = cx - ax, cy - ay
    s.ux, s.uy = np.cumsum(dt * c), np.cumsum(dt * sn)
    s.px, s.py = np.cumsum(dt * s.ux), np.cumsum(dt * s.uy)
    s.kx, s.ky = np.cumsum(t * dcx), np.cumsum(t * dcy)
    s.lx, s.ly = np.cumsum(dt * s.kx), np.cumsum(dt * s.ky)
    s.h, s.dcx, s.dcy = dt, dcx, dcy
    s.vx, s.vy, s.cos, s.sin = vx, vy, c, sn
    s.ht = _filled(dt)
    return _assemble3(s, st), _pose_rows3(s), s


def error_covariance_batch(model: NoiseModel, dt: np.ndarray, out: BatchResult,
                           start: PlanarState | None = None,
                           carried: CarriedCovariance | None = None
                           ) -> tuple[OdometryCovariance, CarriedCovariance]:
    """
    Vectorised twin of :class:`ErrorCovariance` over one segment (no stop inside it).

    :param model: noise and bias variances of the segment (``model.algorithm`` chooses).
    :param dt: (N,) time steps, s (0 at a gap).
    :param out: the algorithm's batch output for those samples (yaw, v, v_left).
    :param start: the state the segment started from (its velocity matters for
        Algorithm 3); default at rest.
    :param carried: the pose covariance at the start; default zero.
    :returns: the covariance after every sample (fields of shape (N,)), and what a segment
        starting after the last sample would carry (:meth:`ErrorCovariance.carried`).
    """
    carried = carried or CarriedCovariance()
    dt = np.asarray(dt, dtype=np.float64)
    st = _Start(model, carried)
    n = dt.shape[0]
    if model.algorithm == 1:
        cov, rows, sums = _batch1(dt, out, st)
    elif model.algorithm == 3:
        s = start or PlanarState()
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        v0 = (s.v * c - s.v_left * sn, s.v * sn + s.v_left * c)
        cov, rows, sums = _batch3(dt, out, st, v0)
    elif model.algorithm == 2:
        var_xy, var_yaw, var_v = covariance_batch(model, dt, np.asarray(out.v, np.float64))
        p = carried.pose
        big = var_xy + max(p[0][0], p[1][1])
        zero = np.zeros(n)
        cov = OdometryCovariance(big, zero, big, zero, zero,
                                 np.minimum(var_yaw + p[2][2], math.pi ** 2), var_v, zero,
                                 zero + UNOBSERVED_VARIANCE, zero, zero,
                                 zero + UNOBSERVED_VARIANCE)
        rows = None
    else:
        raise ValueError(f'algorithm must be 1, 2 or 3, got {model.algorithm!r}')
    cov = OdometryCovariance(*(np.broadcast_to(np.asarray(getattr(cov, f), np.float64),
                                               (n,)).copy() for f in COVARIANCE_FIELDS))
    if n == 0:
        return cov, carried
    if rows is None:
        return cov, CarriedCovariance(_pose_tuple(cov, -1), carried.pose_bias)
    txx, txy, tyy = (_last(v) for v in _timing(sums, st))
    return cov, CarriedCovariance(_pose_tuple(cov, -1, txx, txy, tyy), _carry(st, rows))


# -- Odometry layout --------------------------------------------------------------------

#: Row-major 6x6 slots of the pose covariance (x, y, z, roll, pitch, yaw) per field.
POSE_SLOTS = {'x_x': (0,), 'x_y': (1, 6), 'y_y': (7,), 'x_yaw': (5, 30), 'y_yaw': (11, 31),
              'yaw_yaw': (35,)}
#: Row-major 6x6 slots of the twist covariance (vx, vy, vz, wx, wy, wz) per field.
TWIST_SLOTS = {'v_v': (0,), 'v_vl': (1, 6), 'vl_vl': (7,), 'v_w': (5, 30), 'vl_w': (11, 31),
               'w_w': (35,)}


def odometry_covariances(cov: OdometryCovariance) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the full row-major Odometry pose and twist covariances.

    Pose over (x, y, z, roll, pitch, yaw) in odom: the (x, y, yaw) block of ``cov``, z, roll
    and pitch unobserved (:data:`UNOBSERVED_VARIANCE`, uncorrelated). Twist over (vx, vy, vz,
    wx, wy, wz) in base_link: the (v, v_left, yaw rate) block, vz, wx, wy unobserved.

    :returns: (pose, twist), shape (36,) for a float ``cov``, (N, 36) for arrays.
    """
    shape = np.shape(np.asarray(cov.x_x))
    pose = np.zeros(shape + (36,))
    twist = np.zeros(shape + (36,))
    for k in (14, 21, 28):
        pose[..., k] = UNOBSERVED_VARIANCE
        twist[..., k] = UNOBSERVED_VARIANCE
    for target, slots in ((pose, POSE_SLOTS), (twist, TWIST_SLOTS)):
        for name, where in slots.items():
            for k in where:
                target[..., k] = getattr(cov, name)
    return pose, twist


def fill_odometry_covariance(cov: OdometryCovariance, pose: MutableSequence[float],
                             twist: MutableSequence[float]) -> None:
    """
    Write the variable slots of one sample's covariance into Odometry's 36-float arrays.

    The constant slots (the unobserved z, roll, pitch, vz, wx, wy, and zero correlations)
    are those :func:`odometry_diagonals` sets once, so a message can be reused per sample.

    :param cov: one sample's covariance (float fields).
    :param pose: ``msg.pose.covariance``, written in place; ``twist`` likewise.
    """
    x_y, x_yaw, y_yaw = float(cov.x_y), float(cov.x_yaw), float(cov.y_yaw)
    pose[0] = float(cov.x_x)
    pose[1] = pose[6] = x_y
    pose[7] = float(cov.y_y)
    pose[5] = pose[30] = x_yaw
    pose[11] = pose[31] = y_yaw
    pose[35] = float(cov.yaw_yaw)
    v_vl, v_w, vl_w = float(cov.v_vl), float(cov.v_w), float(cov.vl_w)
    twist[0] = float(cov.v_v)
    twist[1] = twist[6] = v_vl
    twist[7] = float(cov.vl_vl)
    twist[5] = twist[30] = v_w
    twist[11] = twist[31] = vl_w
    twist[35] = float(cov.w_w)


def odometry_diagonals(var_xy: ArrayOrFloat, var_yaw: ArrayOrFloat, var_v: ArrayOrFloat,
                       var_yaw_rate: ArrayOrFloat) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the diagonals of the Odometry pose and twist covariances (the diagonal layout).

    Pose over (x, y, z, roll, pitch, yaw): var_xy, var_xy, then unobserved z, roll, pitch,
    then var_yaw. Twist in the child frame over (vx, vy, vz, wx, wy, wz): var_v, an unobserved
    lateral speed, vz, wx, wy, then var_yaw_rate. Scalars give shape (6,), arrays (N, 6).
    """
    var_xy, var_yaw, var_v, var_yaw_rate = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (var_xy, var_yaw, var_v, var_yaw_rate)))
    big = np.full(var_xy.shape, UNOBSERVED_VARIANCE)
    pose = np.stack([var_xy, var_xy, big, big, big, var_yaw], axis=-1)
    twist = np.stack([var_v, big, big, big, big, var_yaw_rate], axis=-1)
    return pose, twist


# -- the heuristic (Algorithm 2; Algorithm 1 for callers of the old interface) ------------

class DiagonalCovariance:
    """
    The documented heuristic diagonal, per sample (constant cost): see the module docstring.

    Algorithm 2 runs it behind :class:`ErrorCovariance`; for Algorithms 1 and 3 it is the old
    upper bound (about 2.4x too wide in variance on the simulated runs), kept for callers not
    yet moved to :class:`ErrorCovariance`.
    """

    def __init__(self, model: NoiseModel) -> None:
        """Start with zero uncertainty at the calibration instant."""
        self._m = model
        self._se_a = model.se_a_max
        self._t = 0.0
        self._sum_dt2 = 0.0
        self._std_xy = 0.0

    def step(self, dt: float, v: float) -> tuple[float, float, float]:
        """
        Advance by ``dt`` (s) at speed ``v`` (m/s).

        :returns: (var_xy in m², var_yaw in rad², var_v in (m/s)²).
        """
        m = self._m
        self._t += dt
        self._sum_dt2 += dt * dt
        var_v = m.sigma_a ** 2 * self._sum_dt2 + (self._se_a * self._t) ** 2
        if m.algorithm != 2:
            var_yaw = m.sigma_w ** 2 * self._sum_dt2 + (m.se_w * self._t) ** 2
        else:
            var_yaw = min(var_v / max(v * v, m.min_speed ** 2, 1e-12), math.pi ** 2)
        self._std_xy += dt * math.sqrt(var_v + v * v * var_yaw)
        return self._std_xy ** 2, var_yaw, var_v


def covariance_batch(model: NoiseModel, dt: np.ndarray, v: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised twin of :meth:`DiagonalCovariance.step`: arrays var_xy, var_yaw, var_v."""
    t = np.cumsum(dt)
    sum_dt2 = np.cumsum(dt * dt)
    var_v = model.sigma_a ** 2 * sum_dt2 + (model.se_a_max * t) ** 2
    if model.algorithm != 2:
        var_yaw = model.sigma_w ** 2 * sum_dt2 + (model.se_w * t) ** 2
    else:
        var_yaw = np.minimum(var_v / np.maximum(np.maximum(v * v, model.min_speed ** 2), 1e-12),
                             math.pi ** 2)
    std_xy = np.cumsum(dt * np.sqrt(var_v + v * v * var_yaw))
    return std_xy ** 2, var_yaw, var_v
