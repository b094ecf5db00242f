"""
Run the real ``tracker`` node in-process on a recording.

Its Imu messages are published over DDS and the Odometry the node publishes is collected.
Used by ``demo``; no ROS install is needed beyond the wheels.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import time
from typing import Callable

from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.io.recording import ImuRecording
from imu_planar_odom.ros.conversions import fill_imu, new_imu, quaternion_to_yaw, stamp_to_ns
from imu_planar_odom.ros.node import TrackerNode
from nav_msgs.msg import Odometry, Path
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import Imu

_RELIABLE_ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                           reliability=QoSReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class NodeRun:
    """
    What the node published for one recording.

    :param stamp_ns: (N,) Odometry stamps, ns.
    :param x: (N,) m in odom; ``y`` likewise; ``yaw`` rad in (-pi, pi].
    :param path_poses: poses in the last Path message.
    :param bias: the node's calibration result (``None`` if it never calibrated).
    :param d: path length at the end, m (eq. 7).
    :param counters: the node's sample counters.
    """

    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    path_poses: int
    bias: RestBias | None
    d: float
    counters: dict[str, int]


def run_node_on_recording(rec: ImuRecording, params: dict[str, object] | None = None,
                          progress: Callable[[int, int], None] | None = None,
                          hang_guard_s: float = 120.0) -> NodeRun:
    """
    Publish ``rec`` to a fresh ``tracker`` node on a private Context; return its output.

    The node's subscription is forced to ``imu_qos: reliable`` so nothing is lost; messages go
    through Fast DDS as they would between processes.
    """
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    overrides = [Parameter('imu_qos', value='reliable')]
    overrides += [Parameter(k, value=v) for k, v in (params or {}).items()]
    node = feeder = executor = None
    try:
        node = TrackerNode(context=ctx, parameter_overrides=overrides)
        feeder = Node('tracker_feeder', context=ctx)
        pub = feeder.create_publisher(Imu, 'imu', _RELIABLE_ALL)
        odom: list[Odometry] = []
        paths: list[Path] = []
        feeder.create_subscription(Odometry, 'odom', odom.append, _RELIABLE_ALL)
        feeder.create_subscription(Path, 'path', paths.append, 10)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.add_node(feeder)
        deadline = time.monotonic() + hang_guard_s

        def spin_until(cond: Callable[[], bool], what: str) -> None:
            while not cond():
                if time.monotonic() > deadline:
                    raise TimeoutError(f'no {what} within {hang_guard_s:g} s')
                executor.spin_once(timeout_sec=0.05)

        spin_until(lambda: pub.get_subscription_count() >= 1
                   and feeder.count_publishers('odom') >= 1, 'DDS discovery')
        msg = new_imu('imu_link')
        n = len(rec)
        for i, (t, a, g) in enumerate(zip(rec.stamp_ns.tolist(), rec.accel.tolist(),
                                          rec.gyro.tolist())):
            pub.publish(fill_imu(msg, t, a, g))
            if i % 100 == 99:
                executor.spin_once(timeout_sec=0.0)
                if progress is not None:
                    progress(i + 1, n)
        c = node.tracker.counters
        spin_until(lambda: c.received >= n, 'delivery of every Imu message')
        published = c.integrated + c.calibrations
        spin_until(lambda: len(odom) >= published, 'Odometry for every integrated sample')
        if odom:
            spin_until(lambda: paths and paths[-1].header.stamp == odom[-1].header.stamp,
                       'the final Path')
        state = node.tracker.state
        return NodeRun(
            stamp_ns=np.array([stamp_to_ns(m.header.stamp) for m in odom], dtype=np.int64),
            x=np.array([m.pose.pose.position.x for m in odom]),
            y=np.array([m.pose.pose.position.y for m in odom]),
            yaw=np.array([quaternion_to_yaw(m.pose.pose.orientation) for m in odom]),
            path_poses=len(paths[-1].poses) if paths else 0, bias=node.tracker.bias,
            d=state.d if state is not None else 0.0, counters=c.as_dict())
    finally:
        if executor is not None:
            executor.shutdown()
        for n_ in (feeder, node):
            if n_ is not None:
                n_.destroy_node()
        rclpy.try_shutdown(context=ctx)
