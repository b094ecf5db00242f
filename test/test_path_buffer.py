"""
The serialised Path: rosbags' CDR of the same Path byte for byte, and what rclpy decodes.

rclpy's own ``serialize_message`` leaves its padding bytes uninitialised (they differ run to
run), so the byte-for-byte reference is rosbags' serialiser, which zeroes them; rclpy must
decode the bytes to the message rclpy would build from the same poses.
"""

from __future__ import annotations

import math

from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.io.path_buffer import capped, PathBuffer, pose_count
from imu_planar_odom.ros.conversions import ns_to_stamp, pose_stamped
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message


def reference(frame: str, poses: list[tuple[int, float, float, float]], stamp_ns: int) -> Path:
    msg = Path()
    msg.header.frame_id = frame
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.poses = [pose_stamped(frame, t, PlanarState(x=x, y=y, yaw=yaw)) for t, x, y, yaw in poses]
    return msg


def rosbags_cdr(msg: Path) -> bytes:
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types

    def header(h: object) -> object:
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=h.stamp.sec, nanosec=h.stamp.nanosec),
            frame_id=h.frame_id)

    def pose(p: object) -> object:
        q, o = p.pose.position, p.pose.orientation
        return T['geometry_msgs/msg/PoseStamped'](header=header(p.header), pose=T[
            'geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=q.x, y=q.y, z=q.z),
                                      orientation=T['geometry_msgs/msg/Quaternion'](
                                          x=o.x, y=o.y, z=o.z, w=o.w)))

    out = T['nav_msgs/msg/Path'](header=header(msg.header), poses=[pose(p) for p in msg.poses])
    return bytes(ts.serialize_cdr(out, 'nav_msgs/msg/Path'))


def check(data: bytes, msg: Path) -> None:
    assert data == rosbags_cdr(msg)
    assert deserialize_message(data, Path) == msg
    assert len(data) == len(serialize_message(msg))


@pytest.mark.parametrize('frame', ['', 'o', 'od', 'odo', 'odom', 'map_1', 'world2', 'odom_ab',
                                   'odometry', 'long/frame_name'])
@pytest.mark.parametrize('n', [0, 1, 2, 7])
def test_bytes_equal_rclpy(frame: str, n: int) -> None:
    rng = np.random.default_rng(len(frame) * 10 + n)
    poses = [(1_700_000_000_000_000_000 + k * 123_456_789, *rng.normal(0, 5, 2).tolist(),
              float(rng.uniform(-math.pi, math.pi))) for k in range(n + 1)]
    buf = PathBuffer(frame)
    for p in poses[:n]:
        buf.append(*p)
    stamp = poses[-1][0]
    check(buf.serialize(stamp), reference(frame, poses[:n], stamp))
    check(buf.serialize(stamp, buf.record(*poses[-1])), reference(frame, poses, stamp))
    back = deserialize_message(buf.serialize(stamp, buf.record(*poses[-1])), Path)
    assert len(back.poses) == n + 1 and back.header.frame_id == frame
    assert pose_count(serialize_message(back)) == n + 1


def test_cap_is_the_node_rule() -> None:
    buf = PathBuffer('odom')
    poses = [(k * 10_000_000, float(k), 0.0, 0.0) for k in range(1000)]
    kept = []
    for p in poses:
        buf.append(*p)
        buf.cap(37)
        kept = capped(kept + [p], 37)
        assert len(buf) == len(kept)
    check(buf.serialize(poses[-1][0]), reference('odom', kept, poses[-1][0]))


@pytest.mark.parametrize('frame', ['', 'o', 'odom', 'odom_ab'])
@pytest.mark.parametrize('start', [0, 150])
def test_move_rewrites_the_poses_at_the_stamps_given(frame: str, start: int) -> None:
    # A thinned path, then a stop's correction from pose ``start`` on: every stamp of the
    # segment, most of them not kept (and some between the kept ones).
    rng = np.random.default_rng(start + len(frame))
    poses = [(1_700_000_000_000_000_000 + 10_000_000 * k, *rng.normal(0, 3, 2).tolist(),
              float(rng.uniform(-math.pi, math.pi))) for k in range(200)]
    buf = PathBuffer(frame)
    assert buf.last_xy is None and buf.move([poses[0][0]], [1j]) == 0
    kept: list[tuple[int, float, float, float]] = []
    for p in poses:
        buf.append(*p)
        buf.cap(37)
        kept = capped(kept + [p], 37)
    seg = list(range(poses[start][0] - 5_000_000, poses[-1][0] + 1, 5_000_000))
    xy = [complex(*rng.normal(0, 3, 2)) for _ in seg]
    new = dict(zip(seg, xy))
    want = [(t, new[t].real, new[t].imag, yaw) if t in new else (t, x, y, yaw)
            for t, x, y, yaw in kept]
    moved = buf.move(seg, xy)
    assert moved == sum(t in new for t, *_ in kept) and moved >= 2
    stamp = poses[-1][0]
    check(buf.serialize(stamp), reference(frame, want, stamp))
    assert buf.last_xy == (want[-1][1], want[-1][2])
    # Nothing to move: no stamps, or stamps after the newest pose.
    assert buf.move([], []) == 0 and buf.move([stamp + 1], [1j]) == 0
    # The moved poses stay moved through more appends and caps.
    more = [(stamp + 10_000_000 * k, float(k), 0.0, 0.0) for k in range(1, 40)]
    for p in more:
        buf.append(*p)
        buf.cap(37)
        want = capped(want + [p], 37)
    check(buf.serialize(more[-1][0]), reference(frame, want, more[-1][0]))
