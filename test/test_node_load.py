"""
The tracker under load: bursts, a publisher that goes and comes back, parameter changes.

A burst of 10 000 messages, a publisher replaced mid-stream, and parameter changes during the
stream: no crash, no corrupted pose, and counts that add up (received = integrated +
stationary + used for calibration + dropped by reason).
"""

from __future__ import annotations

import math
import threading

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.ros.conversions import fill_imu, imu_messages, new_imu, stamp_to_ns
from imu_planar_odom.ros.loopback import Loopback, RELIABLE_ALL
from imu_planar_odom.ros.node import TrackerNode
from imu_planar_odom.sim.motion import loop, SensorErrors, simulate
import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

ERRORS = SensorErrors(accel_bias=(0.05, -0.04, 0.1), gyro_bias=(0.001, -0.002, 0.006),
                      accel_noise=0.01, gyro_noise=0.002)
T0 = 1_700_000_000_000_000_000


def adds_up(node: TrackerNode) -> None:
    """Check that every message taken has exactly one fate, and the diagnostics agree."""
    c = node.status_counts()
    _, _, v = node.diagnostics()
    assert v['received'] == node.received == sum(c.values())
    assert v['received'] == (v['integrated'] + v['stationary'] + v['calibration']
                             + v['time jumps'] + v['dropped non_finite'] + v['dropped zero_stamp']
                             + v['dropped not_after'] + v['dropped gap']
                             + v['dropped face_down'])


def rest_messages(n: int, start_ns: int = T0) -> list[Imu]:
    rng = np.random.default_rng(5)
    out = []
    for k in range(n):
        m = new_imu('imu_link')
        out.append(fill_imu(m, start_ns + k * 10_000_000,
                            (rng.normal(0, 0.01), rng.normal(0, 0.01), 9.81 + rng.normal(0, 0.01)),
                            (rng.normal(0, 0.002), rng.normal(0, 0.002), rng.normal(0, 0.002))))
    return out


def test_a_burst_on_sensor_data_keeps_the_newest_and_the_pose_at_rest(ros_context: object
                                                                      ) -> None:
    node = TrackerNode(context=ros_context)  # default: sensor_data, depth 100
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        burst = rest_messages(10_000)
        for m in burst:  # at once: nobody spins meanwhile
            h.pub.publish(m)
        # A later message, sent one at a time until it arrives, marks the end of the burst.
        tail = rest_messages(400, start_ns=T0 + 100_000_000_000)
        for m in tail:
            h.pub.publish(m)
            n = node.received
            h.spin_until(lambda: node.received > n, 'the next message')
        taken = node.received - len(tail)
        # Best effort: what DDS delivers of a burst nobody reads depends on its buffers (here
        # often none of it); never more than sent, and the hole it leaves is one gap at most.
        assert 0 <= taken <= 10_000
        adds_up(node)
        assert node.diagnostics()[2]['dropped gap'] <= 1
        p = h.odom[-1].pose.pose.position
        assert math.isfinite(p.x) and math.hypot(p.x, p.y) < 0.01  # at rest, whatever arrived
    finally:
        h.close()
        node.destroy_node()


def test_a_reliable_burst_from_another_thread_arrives_whole(ros_context: object) -> None:
    rec, _ = simulate(loop(), errors=ERRORS, seed=4)
    msgs = list(imu_messages(rec))[:10_000]
    node = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('imu_qos', value='reliable')])
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        sender = threading.Thread(target=lambda: [h.pub.publish(m) for m in msgs])
        sender.start()  # as fast as the reliable writer lets it
        h.spin_until(lambda: not sender.is_alive() and node.received == len(msgs),
                     'all 10 000 messages')
        sender.join()
        adds_up(node)
        n = len(msgs)
        ref = track_arrays(rec.stamp_ns[:n], rec.accel[:n], rec.gyro[:n],
                           TrackerConfig()).trajectory
        h.spin_until(lambda: h.odom and stamp_to_ns(h.odom[-1].header.stamp) == int(
            ref.stamp_ns[-1]), 'the last Odometry')
        p = h.odom[-1].pose.pose.position
        assert math.hypot(p.x - ref.x[-1], p.y - ref.y[-1]) < 1e-9
    finally:
        h.close()
        node.destroy_node()


def test_a_publisher_that_goes_and_comes_back(ros_context: object) -> None:
    rec, _ = simulate(loop(), errors=ERRORS, seed=6)
    msgs = list(imu_messages(rec))
    half = len(msgs) // 2
    node = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('imu_qos', value='reliable')])
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        h.feed(msgs[:half])
        h.spin_until(lambda: node.received == half, 'the first half')
        h.node.destroy_publisher(h.pub)  # the phone's driver dies ...
        h.spin_until(lambda: node.count_publishers('imu') == 0, 'the publisher to leave')
        other = Node('imu_driver_again', context=ros_context)  # ... and a new one starts
        h.executor.add_node(other)
        h.pub = other.create_publisher(Imu, 'imu', RELIABLE_ALL)
        h.spin_until(lambda: h.pub.get_subscription_count() >= 1, 'the new publisher')
        h.feed(msgs[half:])
        h.spin_until(lambda: node.received == len(msgs), 'the second half')
        adds_up(node)
        ref = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory
        h.spin_until(lambda: stamp_to_ns(h.odom[-1].header.stamp) == int(ref.stamp_ns[-1]),
                     'the last Odometry')
        p = h.odom[-1].pose.pose.position
        assert math.hypot(p.x - ref.x[-1], p.y - ref.y[-1]) < 1e-9  # as if nothing happened
        other.destroy_node()
    finally:
        h.close()
        node.destroy_node()


def test_parameter_changes_during_the_stream(ros_context: object) -> None:
    rec, _ = simulate(loop(), errors=ERRORS, seed=7)
    msgs = list(imu_messages(rec))
    third = len(msgs) // 3
    node = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('imu_qos', value='reliable')])
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        h.feed(msgs[:third])
        # Not core: the stream goes on; core: calibration again, counts kept across.
        assert node.set_parameters([Parameter('path_min_distance', value=0.05),
                                    Parameter('path_max_poses', value=50)])[0].successful
        h.feed(msgs[third:2 * third])
        refused = node.set_parameters([Parameter('max_dt', value=-1.0)])[0]
        assert not refused.successful and 'max_dt' in refused.reason
        assert node.set_parameters([Parameter('zupt_stop_time', value=10.0)])[0].successful
        h.feed(msgs[2 * third:])
        h.spin_until(lambda: node.received == len(msgs), 'every message')
        adds_up(node)
        c = node.status_counts()
        assert c['calibrated'] == 2  # once at start, once after the core change
        assert node.path_poses < 50
        p = h.odom[-1].pose.pose.position
        assert math.isfinite(p.x) and math.isfinite(p.y)
        assert node.get_parameter('max_dt').value == 0.5
    finally:
        h.close()
        node.destroy_node()
