"""
Write rosbag2 bags (metadata version 9, MCAP storage) that ROS 2 Jazzy and Foxglove read.

:func:`write_imu_bag` writes ``sensor_msgs/Imu`` (payloads packed with numpy,
:mod:`~imu_planar_odom.io.imu_cdr_pack`); :func:`write_odometry_bag` a track as
``nav_msgs/Odometry`` (rosbags' message objects) and ``nav_msgs/Path`` (serialised as the node
does, :class:`~imu_planar_odom.io.path_buffer.PathBuffer`). Every topic gets the offered QoS
profile :data:`OFFERED_QOS`; every write is staged by
:func:`~imu_planar_odom.io.signals_and_staging.atomic_output_dir`. See docs/recordings.md,
*The bag*.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
import math
from pathlib import Path
import re

from imu_planar_odom.io.errors import OptionError, OutputError
from imu_planar_odom.io.imu_cdr_pack import pack_imu_payloads
from imu_planar_odom.io.noise import estimate_rest_covariance
from imu_planar_odom.io.path_buffer import PathBuffer
from imu_planar_odom.io.recording import ImuRecording, MAX_STAMP_NS
from imu_planar_odom.io.signals_and_staging import atomic_output_dir
import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import get_typestore, Stores

#: The typestore whose definitions and RIHS01 hashes go into the bag.
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

IMU_TYPE = 'sensor_msgs/msg/Imu'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
PATH_TYPE = 'nav_msgs/msg/Path'

#: rosbag2 metadata version written (the Jazzy one).
BAG_VERSION = 9

#: ``RMW_DURATION_INFINITE`` as rosbag2 writes it into offered_qos_profiles.
QOS_INFINITE = QosTime(sec=9223372036, nsec=854775807)

#: QoS depth of the offered profile (keep-last).
QOS_DEPTH = 10

#: The one offered QoS profile of every topic: what a default rclcpp publisher offers.
OFFERED_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=QOS_DEPTH,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.VOLATILE,
    deadline=QOS_INFINITE,
    lifespan=QOS_INFINITE,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=QOS_INFINITE,
    avoid_ros_namespace_conventions=False,
)


_TOPIC_RE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')
_FRAME_RE = re.compile(r'^[A-Za-z0-9_][A-Za-z0-9_./-]*$')

_Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class BagSummary:
    """
    What a bag writer wrote.

    :param path: the rosbag2 directory.
    :param topics: the topics written, in the order they were added.
    :param message_counts: messages per topic, same order as ``topics``.
    :param message_count: messages in the bag over all topics.
    :param first_stamp_ns: earliest log time (= header stamp), UTC epoch ns.
    :param last_stamp_ns: latest log time, UTC epoch ns.
    :param accel_cov: Imu bags: the linear acceleration covariance written, 3x3, (m/s²)².
    :param gyro_cov: Imu bags: the angular velocity covariance written, 3x3, (rad/s)².
    """

    path: Path
    topics: tuple[str, ...]
    message_counts: tuple[int, ...]
    message_count: int
    first_stamp_ns: int
    last_stamp_ns: int
    accel_cov: np.ndarray | None = None
    gyro_cov: np.ndarray | None = None

    @property
    def topic(self) -> str:
        """Return the first (for an IMU bag the only) topic."""
        return self.topics[0]


def validate_topic(topic: str) -> None:
    """Raise OptionError unless ``topic`` is a fully qualified ROS 2 topic name."""
    if not _TOPIC_RE.match(topic):
        raise OptionError(f'topic {topic!r}: not a fully qualified ROS 2 topic name (expected '
                          "'/' then tokens of letters, digits and '_', not starting with a "
                          "digit, e.g. '/imu')")


def validate_frame_id(frame_id: str, what: str = 'frame_id') -> None:
    """Raise OptionError unless ``frame_id`` is a tf2 frame id (no leading '/')."""
    if not _FRAME_RE.match(frame_id):
        raise OptionError(f'{what} {frame_id!r}: not a tf2 frame id (expected letters, digits, '
                          "'_', '.', '-' or '/', not starting with '/', e.g. 'imu_link')")


def _check_stamps(stamp_ns: np.ndarray) -> tuple[int, int]:
    """
    Return the smallest and the largest stamp, ns.

    :raises OutputError: unless the stamps are integer ns that builtin_interfaces/Time holds.
    """
    if stamp_ns.ndim != 1 or stamp_ns.shape[0] == 0:
        raise OutputError(f'stamps: need a non-empty 1-D array, got shape {stamp_ns.shape}; '
                          'nothing to write')
    if not np.issubdtype(stamp_ns.dtype, np.integer):
        raise OutputError(f'stamps: need integer ns, got dtype {stamp_ns.dtype}')
    lo, hi = int(stamp_ns.min()), int(stamp_ns.max())
    if lo < 0 or hi > MAX_STAMP_NS:
        raise OutputError(f'stamps: {lo} ns .. {hi} ns is outside 0 .. {MAX_STAMP_NS} ns '
                          '(UTC epoch ns that fit builtin_interfaces/Time)')
    return lo, hi


def _as_cov3(cov: np.ndarray, name: str, unit: str) -> np.ndarray:
    """Return ``cov`` as a 3x3 float64 covariance (a (3,) input is the diagonal)."""
    arr = np.asarray(cov, dtype=np.float64)
    if arr.shape == (3,):
        arr = np.diag(arr)
    if arr.shape != (3, 3):
        raise OptionError(f'{name}: need a 3x3 covariance or its 3 diagonal variances in '
                          f'{unit}, got shape {arr.shape}')
    if not np.isfinite(arr).all() or (np.diag(arr) < 0).any() or not np.allclose(arr, arr.T):
        raise OptionError(f'{name}: need a finite symmetric covariance with variances >= 0 '
                          f'{unit}, got {arr.tolist()}')
    return arr


@contextmanager
def _open_bag(out: Path, force: bool,
              custom_data: dict[str, str] | None = None) -> Iterator[Writer]:
    """
    Yield an open rosbags Writer (version-9 MCAP) staged beside ``out``, renamed at the end.

    :raises OutputError: ``out`` exists without ``force``, or rosbags or the OS fail to write.
    """
    with atomic_output_dir(out, force=force, create=False) as staged:
        writer = Writer(staged, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            writer.set_custom_data(key, value)
        try:
            with writer:
                yield writer
        except (WriterError, OSError) as err:
            raise OutputError(f'{out}: cannot write the bag: {err}') from err


#: Imu messages packed per numpy call while writing (bounds the payload memory).
WRITE_CHUNK = 10_000


def _progress_step(n: int) -> int:
    """Return how many messages to write between progress calls (about 200 calls in all)."""
    return max(1, n // 200)


def write_imu_bag(out: Path, rec: ImuRecording, topic: str = '/imu',
                  frame_id: str = 'imu_link', accel_cov: np.ndarray | None = None,
                  gyro_cov: np.ndarray | None = None, force: bool = False,
                  progress: _Progress | None = None) -> BagSummary:
    """
    Write ``rec`` as ``sensor_msgs/msg/Imu`` messages into a new rosbag2 directory.

    One message per sample: ``header.stamp`` = ``rec.stamp_ns`` (UTC epoch), log time = the
    same stamp, ``header.frame_id`` = ``frame_id`` (the phone frame: x right edge, y top edge,
    z out of the screen). ``orientation`` is all zeros with ``orientation_covariance[0] = -1``
    (no orientation estimate, REP-145). ``linear_acceleration`` is the specific force in m/s²
    (+9.81 on z face-up at rest) and ``angular_velocity`` the rate in rad/s, both as recorded.
    The 3x3 covariances (row-major) are the given ones, or, when missing, the recording's own
    rest noise from :func:`~imu_planar_odom.io.noise.estimate_rest_covariance` (zeros, i.e.
    unknown, for a single sample).

    The payloads are packed with numpy, :data:`WRITE_CHUNK` messages at a time
    (:func:`~imu_planar_odom.io.imu_cdr_pack.pack_imu_payloads`, byte for byte rosbags'
    ``serialize_cdr`` of the message objects), and handed to rosbags' Writer one by one.

    :param out: the rosbag2 directory to create (its MCAP file is ``<out>/<out name>.mcap``).
    :param rec: the samples.
    :param topic: fully qualified topic name.
    :param frame_id: tf2 frame of the IMU.
    :param accel_cov: 3x3 (or its (3,) diagonal) linear acceleration covariance, (m/s²)².
    :param gyro_cov: 3x3 (or its (3,) diagonal) angular velocity covariance, (rad/s)².
    :param force: replace an existing ``out``.
    :param progress: called as ``progress(done, total)`` with message counts while writing.
    :returns: what was written.
    :raises OptionError: a bad topic, frame id or covariance.
    :raises OutputError: ``out`` exists without ``force``, an empty recording, non-finite
        values (the first one named), stamps outside ``builtin_interfaces/Time``, or a write
        failure.
    """
    validate_topic(topic)
    validate_frame_id(frame_id, 'frame_id')
    n = len(rec)
    first_ns, last_ns = _check_stamps(rec.stamp_ns)
    _check_finite('accel', rec.accel, 'm/s²', rec.stamp_ns)
    _check_finite('gyro', rec.gyro, 'rad/s', rec.stamp_ns)
    if accel_cov is None or gyro_cov is None:
        if n >= 2:
            est_accel, est_gyro = estimate_rest_covariance(rec.stamp_ns, rec.accel, rec.gyro)
        else:
            est_accel = est_gyro = np.zeros((3, 3))
        accel_cov = est_accel if accel_cov is None else accel_cov
        gyro_cov = est_gyro if gyro_cov is None else gyro_cov
    acov = _as_cov3(accel_cov, 'accel_cov', '(m/s²)²').reshape(9)
    gcov = _as_cov3(gyro_cov, 'gyro_cov', '(rad/s)²').reshape(9)
    ocov = np.r_[-1.0, np.zeros(8)]  # no orientation estimate

    step = _progress_step(n)
    custom = {'imu_planar_odom.source_format': rec.source_format,
              'imu_planar_odom.time_base': rec.time_base,
              'imu_planar_odom.sources': '\n'.join(rec.sources)}
    with _open_bag(out, force, custom) as writer:
        conn = writer.add_connection(topic, IMU_TYPE, typestore=TYPESTORE,
                                     offered_qos_profiles=[OFFERED_QOS])
        write = writer.write
        for lo in range(0, n, WRITE_CHUNK):
            sl = slice(lo, lo + WRITE_CHUNK)
            rows = pack_imu_payloads(rec.stamp_ns[sl], frame_id, rec.accel[sl], rec.gyro[sl],
                                     acov, gcov, ocov)
            size = rows.shape[1]
            data = memoryview(rows.reshape(-1))
            for j, stamp in enumerate(rec.stamp_ns[sl].tolist()):
                write(conn, stamp, data[j * size:(j + 1) * size])
                if progress is not None and (lo + j + 1) % step == 0:
                    progress(lo + j + 1, n)
    if progress is not None:
        progress(n, n)
    return BagSummary(path=Path(out), topics=(topic,), message_counts=(n,), message_count=n,
                      accel_cov=acov.reshape(3, 3), gyro_cov=gcov.reshape(3, 3),
                      first_stamp_ns=first_ns, last_stamp_ns=last_ns)


def _check_finite(name: str, values: np.ndarray, unit: str,
                  stamp_ns: np.ndarray | None = None) -> None:
    """Raise OutputError naming the first sample of ``values`` (in ``unit``) not finite."""
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argwhere(bad)[0][0])
        at = '' if stamp_ns is None else f' (stamp {stamp_ns[i]} ns)'
        raise OutputError(f'{name}: sample {i}{at} is not finite: {values[i].tolist()} {unit}')


def _check_1d(name: str, arr: np.ndarray, n: int, unit: str) -> np.ndarray:
    """Return ``arr`` as float64 of shape (n,), finite, or raise OutputError."""
    out = np.asarray(arr, dtype=np.float64)
    if out.shape != (n,):
        raise OutputError(f'{name}: need shape ({n},) in {unit}, got {out.shape}')
    _check_finite(name, out, unit)
    return out


def _cov6(diag: np.ndarray | None, name: str, n: int) -> np.ndarray:
    """
    Return (n, 36) row-major 6x6 covariances from (n, 6) diagonals or (n, 36) full matrices.

    Zeros when None.
    """
    cov = np.zeros((n, 36))
    if diag is None:
        return cov
    d = np.asarray(diag, dtype=np.float64)
    if d.shape == (n, 36):
        if not np.isfinite(d).all() or (d[:, ::7] < 0).any():
            raise OptionError(f'{name}: need finite covariances with variances >= 0, shape '
                              f'({n}, 36)')
        return d.copy()
    if d.shape != (n, 6) or not np.isfinite(d).all() or (d < 0).any():
        raise OptionError(f'{name}: need finite variances >= 0 of shape ({n}, 6) (x, y, z in m², '
                          f'roll, pitch, yaw in rad²), got shape {d.shape}')
    cov[:, ::7] = d
    return cov


def _odometry(stamp: int, frames: tuple[str, str], pose: tuple[float, float, float],
              twist: tuple[float, float, float], pose_cov: np.ndarray,
              twist_cov: np.ndarray) -> memoryview:
    """
    Return one serialised ``nav_msgs/msg/Odometry``.

    :param stamp: ``header.stamp``, UTC epoch ns (>= 0).
    :param frames: ``header.frame_id`` (the odom frame) and ``child_frame_id`` (base_link).
    :param pose: x, y in m in the odom frame, and yaw in rad about +z (z = 0, no roll, pitch).
    :param twist: ``linear.x``, ``linear.y`` in m/s along base_link, ``angular.z`` in rad/s.
    :param pose_cov: 36 floats, row-major 6x6; ``twist_cov`` likewise.
    """
    types = TYPESTORE.types
    x, y, yaw = pose
    v, v_left, yaw_rate = twist
    vec = types['geometry_msgs/msg/Vector3']
    sec, nanosec = divmod(stamp, 1_000_000_000)
    msg = types[ODOMETRY_TYPE](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
            frame_id=frames[0]),
        child_frame_id=frames[1],
        pose=types['geometry_msgs/msg/PoseWithCovariance'](
            pose=types['geometry_msgs/msg/Pose'](
                position=types['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
                orientation=types['geometry_msgs/msg/Quaternion'](
                    x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))),
            covariance=pose_cov),
        twist=types['geometry_msgs/msg/TwistWithCovariance'](
            twist=types['geometry_msgs/msg/Twist'](linear=vec(x=v, y=v_left, z=0.0),
                                                   angular=vec(x=0.0, y=0.0, z=yaw_rate)),
            covariance=twist_cov))
    return TYPESTORE.serialize_cdr(msg, ODOMETRY_TYPE)


def write_odometry_bag(out: Path, stamp_ns: np.ndarray, x: np.ndarray, y: np.ndarray,
                       yaw: np.ndarray, v: np.ndarray, yaw_rate: np.ndarray,
                       odom_frame: str = 'odom', base_frame: str = 'base_link',
                       odom_topic: str = '/odom', path_topic: str | None = '/path',
                       path_period_s: float = 0.2, path_min_distance_m: float = 0.0,
                       path_max_poses: int = 10000,
                       pose_cov_diag: np.ndarray | None = None, force: bool = False,
                       twist_cov_diag: np.ndarray | None = None,
                       progress: _Progress | None = None,
                       v_left: np.ndarray | None = None) -> BagSummary:
    """
    Write a planar trajectory as ``nav_msgs/Odometry`` plus a growing ``nav_msgs/Path``.

    Odometry, one per sample, log time = header stamp: ``header.frame_id`` = ``odom_frame``,
    ``child_frame_id`` = ``base_frame``; pose (x, y, 0) m in the odom frame with orientation a
    rotation of ``yaw`` rad about +z; twist in the child frame: ``linear.x`` = ``v`` m/s,
    ``linear.y`` = ``v_left`` m/s (0 when not given), ``angular.z`` = ``yaw_rate`` rad/s, all
    else zero. Covariances are 6x6 row-major over (x, y, z, roll, pitch, yaw) and (vx, vy, vz,
    wx, wy, wz), from per-sample diagonals (N, 6) or full matrices (N, 36), zeros when not
    given.

    Path (for Foxglove): at the first sample and then at the first sample on or after each
    further multiple of ``path_period_s`` of stamp time from the first stamp (one path per
    period at most), frame ``odom_frame``, poses cumulative from the start. Each path message
    adds the current pose, kept only if it lies at least ``path_min_distance_m`` from the last
    kept pose (otherwise it appears only as the end of that one message). ``path_max_poses``
    caps each message, so the path messages of a T-second run hold at most
    (T / period)·path_max_poses poses in all (``track`` uses 1 s and 1000: 3.6e6 per hour).

    :param out: the rosbag2 directory to create.
    :param stamp_ns: int64, shape (N,), UTC epoch ns.
    :param x: shape (N,), position x in the odom frame, m.
    :param y: shape (N,), position y in the odom frame, m.
    :param yaw: shape (N,), heading about +z in the odom frame, rad.
    :param v: shape (N,), forward speed along base_link x, m/s.
    :param yaw_rate: shape (N,), rate about +z, rad/s.
    :param odom_frame: the fixed frame.
    :param base_frame: the body frame (``child_frame_id``).
    :param odom_topic: Odometry topic.
    :param path_topic: Path topic, or None for no path.
    :param path_period_s: stamp time between path messages, s (> 0).
    :param path_min_distance_m: distance between kept path poses, m (>= 0).
    :param path_max_poses: cap on the poses of one path message (>= 3); see the node's
        ``path_max_poses``.
    :param pose_cov_diag: shape (N, 6), pose covariance diagonals (m², rad²), or (N, 36)
        full row-major matrices, or None.
    :param force: replace an existing ``out``.
    :param twist_cov_diag: shape (N, 6) or (N, 36), twist covariances ((m/s)², (rad/s)²), or
        None.
    :param progress: called as ``progress(done, total)`` with sample counts while writing.
    :param v_left: shape (N,), velocity along base_link y, m/s (Algorithm 3), or None.
    :returns: what was written.
    :raises OptionError: bad names, periods, distances or covariances.
    :raises OutputError: ``out`` exists without ``force``, bad arrays or stamps, or a write
        failure.
    """
    stamps = np.asarray(stamp_ns)
    first_ns, last_ns = _check_stamps(stamps)
    n = stamps.shape[0]
    lefts = np.zeros(n) if v_left is None else v_left
    checked = [_check_1d(name, arr, n, unit).tolist() for name, arr, unit in (
        ('x', x, 'm'), ('y', y, 'm'), ('yaw', yaw, 'rad'), ('v', v, 'm/s'),
        ('yaw_rate', yaw_rate, 'rad/s'), ('v_left', lefts, 'm/s'))]
    xl, yl, yawl, vl, ratel, leftl = checked
    pose_cov = _cov6(pose_cov_diag, 'pose_cov_diag', n)
    twist_cov = _cov6(twist_cov_diag, 'twist_cov_diag', n)
    validate_topic(odom_topic)
    if path_topic is not None:
        validate_topic(path_topic)
        if path_topic == odom_topic:
            raise OptionError(f'path_topic {path_topic!r}: must differ from odom_topic')
    validate_frame_id(odom_frame, 'odom_frame')
    validate_frame_id(base_frame, 'base_frame')
    if not (path_period_s > 0 and math.isfinite(path_period_s)):
        raise OptionError(f'path_period_s: need a finite period > 0 s, got {path_period_s} s')
    if not (path_min_distance_m >= 0 and math.isfinite(path_min_distance_m)):
        raise OptionError(f'path_min_distance_m: need a finite distance >= 0 m, got '
                          f'{path_min_distance_m} m')
    if isinstance(path_max_poses, bool) or not isinstance(path_max_poses, int) \
            or path_max_poses < 3:
        raise OptionError(f'path_max_poses: need an integer >= 3, got {path_max_poses!r}')
    period_ns = max(1, int(round(path_period_s * 1e9)))
    poses = PathBuffer(odom_frame)  # the node's Path, kept serialised
    kept_xy: tuple[float, float] | None = None
    step = _progress_step(n)
    n_path = 0
    next_path_ns: int | None = None
    stamp_list = stamps.tolist()
    with _open_bag(out, force) as writer:
        odom_conn = writer.add_connection(odom_topic, ODOMETRY_TYPE, typestore=TYPESTORE,
                                          offered_qos_profiles=[OFFERED_QOS])
        path_conn = None
        if path_topic is not None:
            path_conn = writer.add_connection(path_topic, PATH_TYPE, typestore=TYPESTORE,
                                              offered_qos_profiles=[OFFERED_QOS])
        for i in range(n):
            stamp = stamp_list[i]
            px, py, pyaw = xl[i], yl[i], yawl[i]
            writer.write(odom_conn, stamp, _odometry(stamp, (odom_frame, base_frame),
                                                     (px, py, pyaw), (vl[i], leftl[i], ratel[i]),
                                                     pose_cov[i], twist_cov[i]))
            if path_conn is not None and (next_path_ns is None or stamp >= next_path_ns):
                # The pose is kept at path_min_distance_m from the last kept one (the first
                # always); one that is not kept ends this path message only.
                if kept_xy is None or math.hypot(px - kept_xy[0], py - kept_xy[1]) \
                        >= path_min_distance_m:
                    poses.append(stamp, px, py, pyaw)
                    poses.cap(path_max_poses)
                    kept_xy = (px, py)
                    path = poses.serialize(stamp)
                else:
                    path = poses.serialize(stamp, poses.record(stamp, px, py, pyaw))
                writer.write(path_conn, stamp, path)
                n_path += 1
                # The next path is due on the grid start + k * period after this one.
                k = (stamp - stamp_list[0]) // period_ns + 1
                next_path_ns = stamp_list[0] + k * period_ns
            if progress is not None and (i + 1) % step == 0:
                progress(i + 1, n)
    if progress is not None:
        progress(n, n)
    topics = (odom_topic,) if path_topic is None else (odom_topic, path_topic)
    counts = (n,) if path_topic is None else (n, n_path)
    return BagSummary(path=Path(out), topics=topics, message_counts=counts,
                      message_count=sum(counts), first_stamp_ns=first_ns,
                      last_stamp_ns=last_ns)
