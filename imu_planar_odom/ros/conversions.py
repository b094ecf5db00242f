"""Conversions between messages and the core's plain numbers (the only place that knows both)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
import math
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion
from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.core.covariance import (fill_odometry_covariance, odometry_diagonals,
                                             OdometryCovariance, POSE_SLOTS, TWIST_SLOTS)
from imu_planar_odom.io.cdr import align
from imu_planar_odom.io.recording import ImuRecording
from nav_msgs.msg import Odometry
import numpy as np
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


def odometry_padding(odom_frame: str, base_frame: str) -> tuple[tuple[int, int], ...]:
    """
    Return the alignment padding of a serialised Odometry with these frames: (start, end) pairs.

    Offsets count from the byte after the encapsulation header; the last pair ends where the
    85 float64 begin. CDR does not say what padding holds (rclpy leaves what was in memory).
    """
    frame_end = 12 + len(odom_frame.encode()) + 1
    child = align(frame_end, 4)
    child_end = child + 4 + len(base_frame.encode()) + 1
    return (frame_end, child), (child_end, align(child_end, 8))


class SerializedOdometry:
    """
    One Odometry kept serialised (CDR) and filled in place per sample: publishing it is a copy.

    The node's per-sample fast path (issue 10). rclpy converts a message from Python to C at
    each publish, about 10 µs for an Odometry and its two 36-float covariances; the bytes are
    published as they are (rclpy's ``publish_raw``), as the Path's are
    (:mod:`~imu_planar_odom.ros.path_buffer`). :meth:`fill` writes what
    :func:`fill_odometry` writes into a reused message, and the bytes equal rclpy's
    ``serialize_message`` of that message, byte for byte (a test compares them over whole
    recordings, for frame ids of every length mod 8). It writes the pose and twist only when
    the state is another object, and the covariance only when it is another object (both are
    frozen: a stop holds one of each).

    Layout (XCDR1, little endian, after the 4-byte encapsulation header): header (int32 sec,
    uint32 nanosec, frame_id as uint32 length with the NUL and the bytes), child_frame_id
    likewise, then 85 float64 from the next multiple of 8: position (3), orientation (4), pose
    covariance (36), linear (3) and angular (3) twist, twist covariance (36).
    """

    _STAMP = struct.Struct('<iI')
    #: Where the pose covariance (36 float64, row-major) starts in the float64 block; the
    #: twist covariance likewise.
    _POSE_COV = 7
    _TWIST_COV = 49
    #: (field, index into the float64 block) of every covariance slot, from the one layout
    #: :data:`~imu_planar_odom.core.covariance.POSE_SLOTS` and ``TWIST_SLOTS``.
    _COV_SLOTS = tuple((name, start + k) for start, slots in ((_POSE_COV, POSE_SLOTS),
                                                              (_TWIST_COV, TWIST_SLOTS))
                       for name, at in slots.items() for k in at)

    def __init__(self, odom_frame: str, base_frame: str) -> None:
        """Serialise the message :func:`new_odometry` builds; find where its numbers are."""
        from rclpy.serialization import serialize_message
        self._buf = bytearray(serialize_message(new_odometry(odom_frame, base_frame)))
        self.padding = padding = odometry_padding(odom_frame, base_frame)
        first = padding[-1][1]
        if len(self._buf) != 4 + first + 8 * 85:
            raise AssertionError(f'unexpected Odometry CDR size {len(self._buf)}')
        for start, end in padding:  # the serialiser leaves them as they were in memory
            self._buf[4 + start:4 + end] = bytes(end - start)
        self._d = np.frombuffer(self._buf, dtype='<f8', count=85, offset=4 + first)
        self.invalidate()

    @property
    def pose_covariance(self) -> np.ndarray:
        """Return the pose covariance as it is now (36 floats, a read-only copy)."""
        return self._d[7:43].copy()

    def invalidate(self) -> None:
        """Forget what was written: the next :meth:`fill` writes every variable field."""
        self._state: PlanarState | None = None
        self._cov: OdometryCovariance | None = None

    def set_yaw_rate_variance(self, value: float) -> None:
        """Write the twist's yaw rate variance (slot 35) until the next covariance is filled."""
        self._d[self._TWIST_COV + 35] = value
        self._cov = None

    def fill(self, stamp_ns: int, s: PlanarState, var_xy: float, var_yaw: float,
             var_v: float, cov: OdometryCovariance | None = None) -> bytes:
        """Write one pose as :func:`fill_odometry` does; return the serialised message."""
        self._STAMP.pack_into(self._buf, 4, *divmod(stamp_ns, 1_000_000_000))
        d = self._d
        if s is not self._state:
            self._state = s
            d[0] = s.x
            d[1] = s.y
            d[5] = math.sin(0.5 * s.yaw)  # yaw_to_quaternion; x and y stay 0.0
            d[6] = math.cos(0.5 * s.yaw)
            d[43] = s.v
            d[44] = s.v_left
            d[48] = s.yaw_rate
        if cov is not None:
            if cov is not self._cov:
                self._cov = cov
                for name, at in self._COV_SLOTS:
                    d[at] = getattr(cov, name)
            return bytes(self._buf)
        self._cov = None
        p = self._POSE_COV
        d[p] = d[p + 7] = var_xy
        d[p + 35] = var_yaw
        d[self._TWIST_COV] = var_v
        return bytes(self._buf)


def pose_stamped(frame_id: str, stamp_ns: int, s: PlanarState) -> PoseStamped:
    """Return the pose of ``s`` as a new PoseStamped in ``frame_id``."""
    p = PoseStamped()
    p.header.frame_id = frame_id
    ns_to_stamp(stamp_ns, p.header.stamp)
    p.pose.position.x, p.pose.position.y = s.x, s.y
    yaw_to_quaternion(s.yaw, p.pose.orientation)
    return p
