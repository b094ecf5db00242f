"""
In-process ROS 2 harness for node tests: feed Imu messages, collect Odometry and Path.

Everything spins on one private Context and executor; waits are conditions checked between
``spin_once`` calls, bounded only by a generous hang guard (never a sleep).
"""

from __future__ import annotations

import time
from typing import Callable

from imu_planar_odom.io.recording import ImuRecording
from imu_planar_odom.ros.conversions import fill_imu, new_imu
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import Imu

HANG_GUARD_S = 60.0
RELIABLE_ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                          reliability=QoSReliabilityPolicy.RELIABLE)


def imu_messages(rec: ImuRecording, frame_id: str = 'imu_link') -> list[Imu]:
    """Return one Imu message per sample of ``rec``."""
    return [fill_imu(new_imu(frame_id), t, a, g)
            for t, a, g in zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist())]


class Harness:
    """A feeder/collector node beside the node under test, on one executor."""

    def __init__(self, context: object, nodes: list[Node] = ()) -> None:
        """Create the helper node in ``context`` and add it and ``nodes`` to an executor."""
        self.node = Node('test_harness', context=context)
        self.pub = self.node.create_publisher(Imu, 'imu', RELIABLE_ALL)
        self.odom: list[Odometry] = []
        self.paths: list[Path] = []
        self.node.create_subscription(Odometry, 'odom', self.odom.append, RELIABLE_ALL)
        self.node.create_subscription(Path, 'path', self.paths.append, 10)
        self.executor = SingleThreadedExecutor(context=context)
        for n in [self.node, *nodes]:
            self.executor.add_node(n)

    def spin_until(self, condition: Callable[[], bool], what: str) -> None:
        """Spin until ``condition()`` holds; fail with ``what`` if the hang guard trips."""
        deadline = time.monotonic() + HANG_GUARD_S
        while not condition():
            assert time.monotonic() < deadline, f'gave up waiting for {what}'
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self) -> None:
        """Wait until the node under test hears our Imu and we hear its Odometry."""
        self.spin_until(lambda: self.pub.get_subscription_count() >= 1
                        and self.node.count_publishers('odom') >= 1, 'discovery')

    def feed(self, messages: list[Imu], expect: Callable[[int], bool] | None = None,
             chunk: int = 100) -> None:
        """Publish ``messages`` in chunks, spinning between them so no queue overflows."""
        for i in range(0, len(messages), chunk):
            for m in messages[i:i + chunk]:
                self.pub.publish(m)
            self.executor.spin_once(timeout_sec=0.0)
        if expect is not None:
            self.spin_until(lambda: expect(len(self.odom)), 'the odometry of every sample')

    def close(self) -> None:
        """Destroy the helper node and the executor."""
        self.executor.shutdown()
        self.node.destroy_node()
