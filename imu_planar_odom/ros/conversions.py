"""Conversions between messages and the core's plain numbers (the only place that knows both)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion
from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.core.covariance import (fill_odometry_covariance, odometry_diagonals,
                                             OdometryCovariance)
from imu_planar_odom.io.recording import ImuRecording
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu


def stamp_to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(stamp_ns: int, out: Time | None = None) -> Time:
    """Return integer nanoseconds as a ``builtin_interfaces/Time`` (filled into ``out``)."""
    t = out if out is not None else Time()
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    t.sec, t.nanosec = sec, nsec
    return t


def imu_values(msg: Imu) -> tuple[int, float, float, float, float, float, float]:
    """Return (stamp ns, a_x, a_y, a_z in m/s², w_x, w_y, w_z in rad/s), phone frame."""
    a = msg.linear_acceleration
    w = msg.angular_velocity
    return stamp_to_ns(msg.header.stamp), a.x, a.y, a.z, w.x, w.y, w.z


def fill_imu(msg: Imu, stamp_ns: int, accel: Sequence[float], gyro: Sequence[float]) -> Imu:
    """
    Write one sample into ``msg``: stamp (ns), specific force (m/s²), rate (rad/s), phone frame.

    Frame id and covariances are left as they are, so a message can be reused per sample.
    """
    ns_to_stamp(stamp_ns, msg.header.stamp)
    a, w = msg.linear_acceleration, msg.angular_velocity
    a.x, a.y, a.z = accel
    w.x, w.y, w.z = gyro
    return msg


def new_imu(frame_id: str, accel_cov: Sequence[float] | None = None,
            gyro_cov: Sequence[float] | None = None,
            orientation_cov: Sequence[float] | None = None) -> Imu:
    """
    Return an Imu message with its frame and covariances (row-major 3x3) set.

    Without ``orientation_cov`` the orientation is marked unknown (element 0 = -1, REP-145).
    """
    msg = Imu()
    msg.header.frame_id = frame_id
    if accel_cov is not None:
        msg.linear_acceleration_covariance = [float(v) for v in accel_cov]
    if gyro_cov is not None:
        msg.angular_velocity_covariance = [float(v) for v in gyro_cov]
    if orientation_cov is not None:
        msg.orientation_covariance = [float(v) for v in orientation_cov]
    else:
        msg.orientation_covariance[0] = -1.0
    return msg


def imu_messages(rec: ImuRecording, frame_id: str = 'imu_link',
                 accel_cov: Sequence[float] | None = None,
                 gyro_cov: Sequence[float] | None = None,
                 orientation_cov: Sequence[float] | None = None) -> Iterator[Imu]:
    """Yield one new Imu message per sample of ``rec`` (phone frame, m/s², rad/s), lazily."""
    covs = [None if c is None else [float(v) for v in c]
            for c in (accel_cov, gyro_cov, orientation_cov)]
    for t, a, g in zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()):
        yield fill_imu(new_imu(frame_id, *covs), t, a, g)


def yaw_to_quaternion(yaw: float, out: Quaternion | None = None) -> Quaternion:
    """Return the rotation of ``yaw`` rad about +z as a unit quaternion."""
    q = out if out is not None else Quaternion()
    q.x, q.y = 0.0, 0.0
    q.z, q.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    return q


def quaternion_to_yaw(q: Quaternion) -> float:
    """Return the yaw (rad, about +z, in (-pi, pi]) of a quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def new_odometry(odom_frame: str, base_frame: str) -> Odometry:
    """Return an Odometry message with frames and the constant covariance entries set."""
    msg = Odometry()
    msg.header.frame_id = odom_frame
    msg.child_frame_id = base_frame
    pose, twist = odometry_diagonals(0.0, 0.0, 0.0, 0.0)
    msg.pose.covariance[::7] = pose
    msg.twist.covariance[::7] = twist
    return msg


def fill_odometry(msg: Odometry, stamp_ns: int, s: PlanarState, var_xy: float, var_yaw: float,
                  var_v: float, cov: OdometryCovariance | None = None) -> Odometry:
    """
    Write one pose into ``msg`` (reused between samples to keep per-sample cost flat).

    Pose in the odom frame (x, y in m; yaw as a quaternion about +z); twist in the child frame
    (linear.x, linear.y = body velocity in m/s, angular.z = yaw rate in rad/s). Covariances are
    row-major 6x6 over (x, y, z, roll, pitch, yaw) and (vx, vy, vz, wx, wy, wz): the full
    blocks of ``cov`` when given, else the diagonal ``var_*`` (see
    :mod:`imu_planar_odom.core.covariance`).
    """
    ns_to_stamp(stamp_ns, msg.header.stamp)
    pose = msg.pose.pose
    pose.position.x, pose.position.y = s.x, s.y
    yaw_to_quaternion(s.yaw, pose.orientation)
    msg.twist.twist.linear.x = s.v
    msg.twist.twist.linear.y = s.v_left
    msg.twist.twist.angular.z = s.yaw_rate
    if cov is not None:
        fill_odometry_covariance(cov, msg.pose.covariance, msg.twist.covariance)
        return msg
    pc = msg.pose.covariance  # the variable slots of odometry_diagonals' layout
    pc[0] = pc[7] = var_xy
    pc[35] = var_yaw
    msg.twist.covariance[0] = var_v
    return msg


def pose_stamped(frame_id: str, stamp_ns: int, s: PlanarState) -> PoseStamped:
    """Return the pose of ``s`` as a new PoseStamped in ``frame_id``."""
    p = PoseStamped()
    p.header.frame_id = frame_id
    ns_to_stamp(stamp_ns, p.header.stamp)
    p.pose.position.x, p.pose.position.y = s.x, s.y
    yaw_to_quaternion(s.yaw, p.pose.orientation)
    return p
