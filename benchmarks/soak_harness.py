"""
The soak harness: a long stream through the real node in-process, with its resources measured.

:func:`run_soak` feeds the soak motion (:mod:`soak_motion`: drive, stop once a minute) to a
``tracker`` with ``imu_qos: reliable`` on a private Context, beside a feeder that reuses one
Imu message and a collector that only counts (so the harness itself does not grow; it takes
the Path raw, as its decoding belongs to a viewer in another process). Per block of
:data:`BLOCK` samples it records the process CPU time and the resident memory. Imported from
``benchmarks/`` (``bench_soak.py``) and by ``test/test_soak_short.py`` with ``benchmarks/`` on
``sys.path``.

**Flat cost** (the project's one definition, used by ``bench_soak.py`` and docs/operations.md): the
CPU time per sample of the last :data:`BLOCK` samples within 1.2 times that of the first
:data:`BLOCK` samples after calibration with the Path already at its cap
(:attr:`SoakResult.flat_ratio`). **Flat memory**: resident memory at the end within 10 % of its
value when the Path reached its cap (:attr:`SoakResult.memory_ratio`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import os
import time

from imu_planar_odom.core.tracker import Status
from imu_planar_odom.io.path_buffer import pose_count
from imu_planar_odom.ros.conversions import fill_imu, new_imu
from imu_planar_odom.ros.loopback import RELIABLE_ALL
from soak_motion import soak_chunks

#: Samples per measured block.
BLOCK = 10_000
#: Samples published between two spins of the executor (well under Fast DDS's 5000 cap).
BURST = 500
#: The flat-cost and flat-memory limits.
FLAT_COST_MAX, FLAT_MEMORY_MAX = 1.2, 1.10


def rss_bytes() -> int:
    """Return this process's resident memory, bytes (Linux ``/proc/self/statm``)."""
    with open('/proc/self/statm', encoding='ascii') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


@dataclass
class SoakResult:
    """
    What the soak measured.

    :param sent: Imu messages published.
    :param received: Imu messages the node took (every status).
    :param counts: the node's samples by status name.
    :param odometry: Odometry messages the collector got; ``paths`` Path messages.
    :param cpu_us: CPU time per sample of each block, µs (process time: feeder, DDS, node,
        collector).
    :param rss: resident memory after each block, bytes.
    :param cap_block: the first block that ended with the Path at its cap (None: never).
    :param calibrated_block: the first block that ended calibrated.
    :param path_poses: poses in the last Path received.
    """

    sent: int = 0
    received: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    odometry: int = 0
    paths: int = 0
    cpu_us: list[float] = field(default_factory=list)
    rss: list[int] = field(default_factory=list)
    cap_block: int | None = None
    calibrated_block: int | None = None
    path_poses: int = 0

    @property
    def first_block(self) -> int | None:
        """Return the first block after calibration with the Path at its cap (its index)."""
        if self.cap_block is None or self.calibrated_block is None:
            return None
        return max(self.cap_block, self.calibrated_block) + 1

    @property
    def flat_ratio(self) -> float | None:
        """Return CPU per sample of the last block over the first one (the flat cost)."""
        first = self.first_block
        if first is None or first >= len(self.cpu_us) - 1:
            return None
        return self.cpu_us[-1] / self.cpu_us[first]

    @property
    def memory_ratio(self) -> float | None:
        """Return resident memory at the end over that when the Path reached its cap."""
        if self.cap_block is None:
            return None
        return self.rss[-1] / self.rss[self.cap_block]

    @property
    def odometry_expected(self) -> int:
        """Return the Odometry messages the node publishes for its counts (one per pose)."""
        return _expected(self.counts) if self.counts else 0


def run_soak(minutes: float, rate_hz: float = 100.0, params: dict[str, object] | None = None,
             progress: Callable[[SoakResult], None] | None = None,
             hang_guard_s: float = 120.0) -> SoakResult:
    """
    Feed ``minutes`` of the soak motion through a tracker in-process; return the measures.

    :param params: tracker parameters beside ``imu_qos: reliable``.
    :param progress: called after each block.
    :raises TimeoutError: the node stopped taking messages for ``hang_guard_s``.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from nav_msgs.msg import Odometry, Path
    from sensor_msgs.msg import Imu
    from imu_planar_odom.ros.node import TrackerNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    result = SoakResult()
    overrides = [Parameter('imu_qos', value='reliable')]
    overrides += [Parameter(k, value=v) for k, v in (params or {}).items()]
    node = TrackerNode(context=ctx, parameter_overrides=overrides)
    helper = Node('soak_feeder', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    try:
        pub = helper.create_publisher(Imu, 'imu', RELIABLE_ALL)

        def on_odom(msg: Odometry) -> None:
            result.odometry += 1

        def on_path(data: bytes) -> None:
            # Raw: a viewer in another process pays for decoding the Path, not the node.
            result.paths += 1
            result.path_poses = pose_count(data)

        helper.create_subscription(Odometry, 'odom', on_odom, RELIABLE_ALL)
        helper.create_subscription(Path, 'path', on_path, 10, raw=True)
        executor.add_node(node)
        executor.add_node(helper)

        def spin_until(condition: Callable[[], bool], what: str) -> None:
            deadline = time.monotonic() + hang_guard_s
            while not condition():
                if time.monotonic() > deadline:
                    raise TimeoutError(f'soak: gave up waiting for {what}')
                executor.spin_once(timeout_sec=0.05)

        spin_until(lambda: pub.get_subscription_count() >= 1
                   and helper.count_publishers('odom') >= 1, 'DDS discovery')
        msg = new_imu('imu_link')
        for stamp, accel, gyro in soak_chunks(minutes, rate_hz, chunk=BLOCK):
            cpu0 = time.process_time()
            rows = zip(stamp.tolist(), accel.tolist(), gyro.tolist())
            for k, (t, a, w) in enumerate(rows, 1):
                pub.publish(fill_imu(msg, t, a, w))
                result.sent += 1
                if k % BURST == 0:
                    sent = result.sent
                    spin_until(lambda: node.received >= sent - BURST, 'the node to keep up')
            sent = result.sent
            spin_until(lambda: node.received >= sent, 'the node to take every message')
            spin_until(lambda: result.odometry >= _expected(node.status_counts()),
                       'the Odometry collector')
            result.cpu_us.append((time.process_time() - cpu0) / len(stamp) * 1e6)
            result.rss.append(rss_bytes())
            block = len(result.cpu_us) - 1
            if result.cap_block is None and node.path_capped:
                result.cap_block = block
            if result.calibrated_block is None and node.tracker.bias is not None:
                result.calibrated_block = block
            result.received = node.received
            result.counts = node.status_counts()
            if progress is not None:
                progress(result)
        node._publish_path()
        spin_until(lambda: result.path_poses > 0, 'the last Path')
        return result
    finally:
        executor.shutdown()
        helper.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _expected(counts: dict[str, int]) -> int:
    """Return the Odometry messages a node has published for ``counts`` (one per pose)."""
    return sum(counts[s.value] for s in (Status.INTEGRATED, Status.STATIONARY,
                                         Status.CALIBRATED))
