"""
The CPU cost of publishing the tracker's Path, per Path size: as a message and serialised.

For each size, a Path of that many poses is published to a matched subscriber (not spun:
what is measured is the publishing side, the node's) as a
``nav_msgs/Path`` message (rclpy converts each PoseStamped to C: what the node did before) and
as the bytes :class:`imu_planar_odom.io.path_buffer.PathBuffer` keeps (a copy), and the CPU
per publish and per second at the default 5 Hz are printed, with the ratio, from one run.
"""

from __future__ import annotations

import os
import time

from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.io.path_buffer import PathBuffer
from imu_planar_odom.ros.conversions import ns_to_stamp, pose_stamped

SIZES = (100, 1000, 2000, 5000, 10000)


def main() -> None:
    """Measure and print."""
    import rclpy
    from nav_msgs.msg import Path
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '77')))
    node = Node('bench_path', context=ctx)
    pub = node.create_publisher(Path, 'path', 5)
    got = []
    node.create_subscription(Path, 'path', lambda m: got.append(len(m.poses)), 5)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    while pub.get_subscription_count() < 1:
        ex.spin_once(timeout_sec=0.05)
    print('Path publish cost (CPU per publish; per second at path_period 0.2 s):')
    for n in SIZES:
        poses = [(1_700_000_000_000_000_000 + k * 10_000_000, 0.01 * k, 0.0, 0.1) for k in
                 range(n)]
        msg = Path()
        msg.header.frame_id = 'odom'
        ns_to_stamp(poses[-1][0], msg.header.stamp)
        msg.poses = [pose_stamped('odom', t, PlanarState(x=x, y=y, yaw=a)) for t, x, y, a in
                     poses]
        buf = PathBuffer('odom')
        for p in poses:
            buf.append(*p)
        reps = max(3, 20000 // n)
        costs = []
        for publish in (lambda: pub.publish(msg), lambda: pub.publish(
                buf.serialize(poses[-1][0]))):
            t0 = time.process_time()
            for _ in range(reps):
                publish()  # the subscriber is matched but not spun: the publisher's cost
            costs.append((time.process_time() - t0) / reps * 1e3)
        print(f'  {n:6d} poses: message {costs[0]:7.2f} ms ({5 * costs[0]:6.1f} ms/s), '
              f'serialised {costs[1]:6.3f} ms ({5 * costs[1]:5.2f} ms/s): '
              f'{costs[0] / costs[1]:5.0f}x cheaper')
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


if __name__ == '__main__':
    main()
