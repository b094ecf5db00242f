"""The one Odometry covariance layout: per message and over arrays, and without ROS."""

from __future__ import annotations

import math
import subprocess
import sys

from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.core.covariance import OdometryCovariance, UNOBSERVED_VARIANCE
from imu_planar_odom.ros.odometry_layout import (odometry_covariances, POSE_SLOTS, pose_trace,
                                                 TWIST_SLOTS, UNOBSERVED_SLOTS)
import numpy as np
import pytest

#: A hand-made covariance: (x, y, yaw) and (v, v_left, yaw rate) blocks, positive definite.
POSE_BLOCK = np.array([[0.04, 0.01, 0.002],
                       [0.01, 0.09, -0.003],
                       [0.002, -0.003, 0.0025]])
TWIST_BLOCK = np.array([[0.0016, 0.0002, 0.00001],
                        [0.0002, 0.0009, -0.00002],
                        [0.00001, -0.00002, 0.0001]])


def _cov(scale: float = 1.0) -> OdometryCovariance:
    """Return the hand-made covariance times ``scale``."""
    p, t = scale * POSE_BLOCK, scale * TWIST_BLOCK
    return OdometryCovariance(x_x=p[0, 0], x_y=p[0, 1], y_y=p[1, 1], x_yaw=p[0, 2],
                              y_yaw=p[1, 2], yaw_yaw=p[2, 2], v_v=t[0, 0], v_vl=t[0, 1],
                              vl_vl=t[1, 1], v_w=t[0, 2], vl_w=t[1, 2], w_w=t[2, 2])


def test_odometry_layout() -> None:
    pose, twist = odometry_covariances(_cov())
    assert pose.shape == twist.shape == (36,)
    planar = [0, 1, 5]  # x, y, yaw of (x, y, z, roll, pitch, yaw); vx, vy, wz likewise
    for flat, block in ((pose, POSE_BLOCK), (twist, TWIST_BLOCK)):
        m = flat.reshape(6, 6)
        np.testing.assert_array_equal(m, m.T)
        np.testing.assert_array_equal(m[np.ix_(planar, planar)], block)
        assert m[2, 2] == m[3, 3] == m[4, 4] == UNOBSERVED_VARIANCE
        assert [k for k in range(36) if flat[k] == UNOBSERVED_VARIANCE] == list(UNOBSERVED_SLOTS)
        # z, roll, pitch (vz, wx, wy) are uncorrelated with everything.
        others = m[np.ix_([2, 3, 4], range(6))]
        assert np.count_nonzero(others) == 3
        assert np.linalg.eigvalsh(m).min() > 0
    assert pose_trace(pose) == POSE_BLOCK[0, 0] + POSE_BLOCK[1, 1] + POSE_BLOCK[2, 2]


def test_arrays_are_the_per_sample_layout_row_by_row() -> None:
    scales = [0.5, 1.0, 3.0]
    rows = [_cov(s) for s in scales]
    # Every field has its slots: the two tables name them all.
    arrays = OdometryCovariance(**{name: np.array([getattr(r, name) for r in rows])
                                   for name in (*POSE_SLOTS, *TWIST_SLOTS)})
    many_pose, many_twist = odometry_covariances(arrays)
    assert many_pose.shape == many_twist.shape == (3, 36)
    for k, row in enumerate(rows):
        pose, twist = odometry_covariances(row)
        np.testing.assert_array_equal(many_pose[k], pose)
        np.testing.assert_array_equal(many_twist[k], twist)


@pytest.mark.parametrize('odom_frame', ['', 'o', 'odom', 'map_odom', 'odometry/frame_x'])
@pytest.mark.parametrize('base_frame', ['b', 'base_link', 'robot/base_footprint'])
def test_serialized_odometry_decodes_to_what_was_written(odom_frame: str,
                                                         base_frame: str) -> None:
    """Decoded by rclpy, every field reads back as written, for frames of any length."""
    from imu_planar_odom.ros.conversions import SerializedOdometry
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    odom = SerializedOdometry(odom_frame, base_frame)
    states = [PlanarState(x=1.0, y=2.0, yaw=0.5, v=0.3, yaw_rate=0.1, v_left=-0.2),
              PlanarState(x=-1.5, y=0.25, yaw=-3.0, v=-0.1, yaw_rate=-0.4, d=9.0)]
    for stamp_ns, state, scale in ((10, states[0], 1.0), (3 * 10**9 + 7, states[1], 2.0),
                                   (1_700_000_000_123_456_789, states[0], 0.5)):
        msg = deserialize_message(odom.fill(stamp_ns, state, _cov(scale)), Odometry)
        assert (msg.header.frame_id, msg.child_frame_id) == (odom_frame, base_frame)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp_ns
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        assert (p.x, p.y, p.z) == (state.x, state.y, 0.0)
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, math.sin(0.5 * state.yaw),
                                        math.cos(0.5 * state.yaw))
        t = msg.twist.twist
        assert (t.linear.x, t.linear.y, t.linear.z) == (state.v, state.v_left, 0.0)
        assert (t.angular.x, t.angular.y, t.angular.z) == (0.0, 0.0, state.yaw_rate)
        pose, twist = odometry_covariances(_cov(scale))
        np.testing.assert_array_equal(msg.pose.covariance, pose)
        np.testing.assert_array_equal(msg.twist.covariance, twist)
        np.testing.assert_array_equal(odom.pose_covariance, pose)
        # Every field decodes as written (above); the length is that of rclpy's serialisation
        # of the decoded message (its padding bytes are unspecified, so they are not compared).
        assert len(serialize_message(msg)) == len(odom.fill(stamp_ns, state, _cov(scale)))


def test_layout_and_parameter_tables_import_without_ros() -> None:
    script = (
        'import sys\n'
        "for m in ('rclpy', 'sensor_msgs', 'nav_msgs', 'geometry_msgs', 'rcl_interfaces',\n"
        "          'builtin_interfaces', 'diagnostic_msgs'):\n"
        '    sys.modules[m] = None\n'
        'import imu_planar_odom.ros.odometry_layout\n'
        'import imu_planar_odom.params.tracker, imu_planar_odom.params.bridge\n'
        'import imu_planar_odom.params.guard\n')
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
