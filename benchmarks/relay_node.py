"""
The minimal relay node ``bench_node_cpu`` compares the ``tracker`` with.

It subscribes to ``imu`` (sensor_msgs/Imu, reliable, keep all: the tracker's
``imu_qos: reliable``), copies each stamp into one reused ``nav_msgs/Odometry`` and publishes
it on ``relay_odom``, on the default executor (``rclpy.spin``). That is the least a node that
turns every Imu message into an Odometry can do in rclpy: what the tracker costs beyond it is
its own work. On SIGINT or SIGTERM it prints ``received N`` and exits 0.

Run: ``python benchmarks/relay_node.py`` (ROS arguments are accepted and passed to rclpy).
"""

from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import Imu

#: The tracker's subscription QoS with ``imu_qos: reliable``.
RELIABLE_ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                          reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.VOLATILE)


class RelayNode(Node):
    """Imu in, one Odometry (the same message object, new stamp) out per message."""

    def __init__(self) -> None:
        """Create the subscription and the publisher."""
        super().__init__('relay')
        self.received = 0
        self._odom = Odometry()
        self._odom.header.frame_id = 'odom'
        self._odom.child_frame_id = 'base_link'
        self._pub = self.create_publisher(Odometry, 'relay_odom', 50)
        self._sub = self.create_subscription(Imu, 'imu', self._on_imu, RELIABLE_ALL)

    def _on_imu(self, msg: Imu) -> None:
        """Copy the stamp, publish."""
        self.received += 1
        self._odom.header.stamp = msg.header.stamp
        self._pub.publish(self._odom)


def main(argv: list[str] | None = None) -> int:
    """Spin until SIGINT or SIGTERM; print the count of messages received; return 0."""
    rclpy.init(args=sys.argv if argv is None else argv)
    node = RelayNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(f'received {node.received}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
