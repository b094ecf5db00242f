"""
Where :class:`~imu_planar_odom.core.covariance.OdometryCovariance` goes in ``nav_msgs/Odometry``.

The pose covariance is row-major 6x6 over (x, y, z, roll, pitch, yaw) in odom, the twist
covariance over (vx, vy, vz, wx, wy, wz) in base_link; z, roll, pitch, vz, wx and wy are
unobserved (:data:`~imu_planar_odom.core.covariance.UNOBSERVED_VARIANCE`, uncorrelated). One
layout, :data:`POSE_SLOTS` and :data:`TWIST_SLOTS`, for the node's messages
(:class:`~imu_planar_odom.ros.conversions.SerializedOdometry`) and for whole trajectories
(:func:`odometry_covariances`, the bags ``track`` writes); numpy only, no rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence

from imu_planar_odom.core.covariance import OdometryCovariance, UNOBSERVED_VARIANCE
import numpy as np

#: Row-major 6x6 slots of the pose covariance (x, y, z, roll, pitch, yaw) per field.
POSE_SLOTS = {'x_x': (0,), 'x_y': (1, 6), 'y_y': (7,), 'x_yaw': (5, 30), 'y_yaw': (11, 31),
              'yaw_yaw': (35,)}
#: Row-major 6x6 slots of the twist covariance (vx, vy, vz, wx, wy, wz) per field.
TWIST_SLOTS = {'v_v': (0,), 'v_vl': (1, 6), 'vl_vl': (7,), 'v_w': (5, 30), 'vl_w': (11, 31),
               'w_w': (35,)}
#: The diagonal slots of z, roll, pitch (pose) and of vz, wx, wy (twist): unobserved.
UNOBSERVED_SLOTS = (14, 21, 28)


def odometry_covariances(cov: OdometryCovariance) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the full row-major Odometry pose and twist covariances of ``cov``.

    :param cov: one sample's covariance (float fields), or N samples' ((N,) fields).
    :returns: (pose, twist), shape (36,) for a float ``cov``, (N, 36) for arrays.
    """
    shape = np.shape(np.asarray(cov.x_x))
    pose = np.zeros(shape + (36,))
    twist = np.zeros(shape + (36,))
    pose[..., UNOBSERVED_SLOTS] = UNOBSERVED_VARIANCE
    twist[..., UNOBSERVED_SLOTS] = UNOBSERVED_VARIANCE
    for target, slots in ((pose, POSE_SLOTS), (twist, TWIST_SLOTS)):
        for name, where in slots.items():
            for at in where:
                target[..., at] = getattr(cov, name)
    return pose, twist


def pose_trace(pose: Sequence[float]) -> float:
    """Return var(x) + var(y) + var(yaw) of a 36-slot pose covariance."""
    return sum(pose[POSE_SLOTS[name][0]] for name in ('x_x', 'y_y', 'yaw_yaw'))
