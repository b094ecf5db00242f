"""
A documented diagonal covariance grown from the rest-window noise (a heuristic, not a filter).

With per-sample accelerometer noise sigma_a (m/s²) and gyro noise sigma_w (rad/s) measured
over the rest window, bias standard errors se_a, se_w, and T the time since integration began::

    var_v   = sigma_a²·Σdt² + (se_a·T)²                      speed, (m/s)²
    var_yaw = sigma_w²·Σdt² + (se_w·T)²                      Algorithm 1, rad²
    var_yaw = min(var_v / max(v², min_speed²), pi²)          Algorithm 2, rad²
    std_xy  = Σ dt·sqrt(var_v + v²·var_yaw)                  each of x and y, m

The published yaw rate has variance sigma_w² + se_w² (Algorithm 1) or is unobserved
(Algorithm 2). The position term adds standard deviations (errors fully correlated in time),
so it errs on the large side. x and y get the same variance; the published pose covariance
puts var_xy on x and y, var_yaw on yaw, and a large value (1e6) on the unobserved z, roll and
pitch.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from imu_planar_odom.core.bias import RestBias
import numpy as np

UNOBSERVED_VARIANCE = 1e6
ArrayOrFloat = np.ndarray | float


@dataclass(frozen=True)
class NoiseModel:
    """
    Noise levels taken from a :class:`RestBias`.

    :param sigma_a: per-sample noise of the body acceleration, m/s².
    :param sigma_w: per-sample noise of w_z, rad/s.
    :param se_a: standard error of the acceleration bias, m/s².
    :param se_w: standard error of the w_z bias, rad/s.
    :param algorithm: 1 or 2 (chooses the heading variance).
    :param min_speed: Algorithm 2's heading hold speed, m/s.
    """

    sigma_a: float
    sigma_w: float
    se_a: float
    se_w: float
    algorithm: int
    min_speed: float

    @classmethod
    def from_bias(cls, bias: RestBias, algorithm: int, min_speed: float) -> NoiseModel:
        """Build the model from the rest-window statistics."""
        return cls(sigma_a=bias.a_fwd_std, sigma_w=bias.gyro_std[2],
                   se_a=max(bias.a_fwd_se, bias.a_left_se), se_w=bias.w_z_se,
                   algorithm=algorithm, min_speed=min_speed)


def yaw_rate_variance(model: NoiseModel) -> float:
    """
    Return the variance of the published yaw rate, (rad/s)².

    Algorithm 1 publishes the bias-corrected gyro: its per-sample noise plus the bias error.
    Algorithm 2 differentiates arg V, which the rest window says nothing about: unobserved.
    """
    if model.algorithm == 1:
        return model.sigma_w ** 2 + model.se_w ** 2
    return UNOBSERVED_VARIANCE


def odometry_diagonals(var_xy: ArrayOrFloat, var_yaw: ArrayOrFloat, var_v: ArrayOrFloat,
                       var_yaw_rate: ArrayOrFloat) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the diagonals of the Odometry pose and twist covariances, the one layout for all.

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


class DiagonalCovariance:
    """Per-sample growth of the diagonal covariance above (constant cost per sample)."""

    def __init__(self, model: NoiseModel) -> None:
        """Start with zero uncertainty at the calibration instant."""
        self._m = model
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
        var_v = m.sigma_a ** 2 * self._sum_dt2 + (m.se_a * self._t) ** 2
        if m.algorithm == 1:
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
    var_v = model.sigma_a ** 2 * sum_dt2 + (model.se_a * t) ** 2
    if model.algorithm == 1:
        var_yaw = model.sigma_w ** 2 * sum_dt2 + (model.se_w * t) ** 2
    else:
        var_yaw = np.minimum(var_v / np.maximum(np.maximum(v * v, model.min_speed ** 2), 1e-12),
                             math.pi ** 2)
    std_xy = np.cumsum(dt * np.sqrt(var_v + v * v * var_yaw))
    return std_xy ** 2, var_yaw, var_v
