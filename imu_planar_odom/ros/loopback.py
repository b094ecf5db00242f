"""
Run the real ``tracker`` node in-process on a recording.

:class:`Loopback` puts a feeder/collector node beside the node under test on one executor of a
private Context: it publishes Imu messages over DDS (reliable, keep all) and collects the
Odometry and Path the node publishes. Waits are conditions checked between ``spin_once`` calls,
bounded by a hang guard, never sleeps. ``demo``, the node tests and ``benchmarks/bench_node.py``
use it; no ROS install is needed beyond the wheels.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
import os
import time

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

RELIABLE_ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                          reliability=QoSReliabilityPolicy.RELIABLE)


class Loopback:
    """A feeder/collector node beside ``nodes`` on one executor of ``context``."""

    def __init__(self, context: Context, nodes: Sequence[Node] = (), imu_topic: str = 'imu',
                 hang_guard_s: float = 120.0) -> None:
        """Create the helper node, its Imu publisher and Odometry/Path collectors."""
        self.node = Node('tracker_loopback', context=context)
        self.pub = self.node.create_publisher(Imu, imu_topic, RELIABLE_ALL)
        self.odom: list[Odometry] = []
        self.paths: list[Path] = []
        self.node.create_subscription(Odometry, 'odom', self.odom.append, RELIABLE_ALL)
        self.node.create_subscription(Path, 'path', self.paths.append, 10)
        self.executor = SingleThreadedExecutor(context=context)
        for n in [self.node, *nodes]:
            self.executor.add_node(n)
        self.hang_guard_s = hang_guard_s

    def spin_until(self, condition: Callable[[], bool], what: str) -> None:
        """
        Spin until ``condition()`` holds.

        :raises TimeoutError: ``what`` did not happen within the hang guard.
        """
        deadline = time.monotonic() + self.hang_guard_s
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f'gave up waiting for {what} after {self.hang_guard_s:g} s')
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self) -> None:
        """Wait until a node hears our Imu and we hear an Odometry publisher."""
        self.spin_until(lambda: self.pub.get_subscription_count() >= 1
                        and self.node.count_publishers('odom') >= 1, 'DDS discovery')

    def feed(self, messages: Iterable[Imu], expect: Callable[[int], bool] | None = None,
             chunk: int = 100, progress: Callable[[int], None] | None = None,
             taken: Callable[[], int] | None = None) -> None:
        """
        Publish ``messages`` in chunks, spinning between them so no DDS queue fills up.

        Everything runs on this one thread, so a publisher that outruns the subscriber would
        block on a full keep-all history and fail: after each chunk the executor spins until
        ``taken()`` (messages the node under test has taken) is within one chunk of what was
        sent, or, without ``taken``, runs the callbacks that are ready.

        :param expect: then spin until ``expect(number of Odometry received)`` holds.
        :param progress: called with the number published so far, every ``chunk``.
        """
        sent = 0
        for m in messages:
            self.pub.publish(m)
            sent += 1
            if sent % chunk == 0:
                if taken is not None:
                    self.spin_until(lambda: taken() >= sent - chunk, 'the node to keep up')
                else:
                    for _ in range(3 * chunk):
                        self.executor.spin_once(timeout_sec=0.0)
                if progress is not None:
                    progress(sent)
        if expect is not None:
            self.spin_until(lambda: expect(len(self.odom)), 'the Odometry of every sample')

    def close(self) -> None:
        """Shut the executor down and destroy the helper node."""
        self.executor.shutdown()
        self.node.destroy_node()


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
    node = loop = None
    try:
        node = TrackerNode(context=ctx, parameter_overrides=overrides)
        loop = Loopback(ctx, [node], hang_guard_s=hang_guard_s)
        loop.wait_matched()
        n = len(rec)
        msg = new_imu('imu_link')
        loop.feed((fill_imu(msg, t, a, g) for t, a, g in zip(
            rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist())),
            progress=(lambda k: progress(k, n)) if progress is not None else None,
            taken=lambda: node.tracker.counters.received)
        c = node.tracker.counters
        loop.spin_until(lambda: c.received >= n, 'delivery of every Imu message')
        published = c.integrated + c.calibrations + c.stationary
        loop.spin_until(lambda: len(loop.odom) >= published,
                        'Odometry for every integrated sample')
        odom = loop.odom
        if odom:
            loop.spin_until(lambda: loop.paths
                            and loop.paths[-1].header.stamp == odom[-1].header.stamp,
                            'the final Path')
        state = node.tracker.state
        return NodeRun(
            stamp_ns=np.array([stamp_to_ns(m.header.stamp) for m in odom], dtype=np.int64),
            x=np.array([m.pose.pose.position.x for m in odom]),
            y=np.array([m.pose.pose.position.y for m in odom]),
            yaw=np.array([quaternion_to_yaw(m.pose.pose.orientation) for m in odom]),
            path_poses=len(loop.paths[-1].poses) if loop.paths else 0, bias=node.tracker.bias,
            d=state.d if state is not None else 0.0, counters=c.as_dict())
    finally:
        if loop is not None:
            loop.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
