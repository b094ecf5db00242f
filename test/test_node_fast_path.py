"""
The node's per-sample fast paths equal the slow constructions they replace (issue 10).

- :class:`~imu_planar_odom.ros.conversions.SerializedOdometry` (one Odometry kept
  serialised, pose and covariance written in place only when they are other objects)
  against :func:`~imu_planar_odom.ros.conversions.fill_odometry` on a reused message, as the
  node did it, serialised by rclpy: byte for byte, over whole recordings with stops, gaps, a
  time jump and the twist's yaw rate variance written at calibration, for frame ids of every
  length mod 8.
- The live node's Odometry against that reference, message for message.
- :func:`~imu_planar_odom.core.algorithms.fast_frozen_init` against the ``__init__`` that
  ``dataclass`` writes; ``Status`` hashed by identity.
- The node's QoS checks of the graph (it has no QoS event handlers): an incompatible
  subscriber is logged once, and the node keeps few waitables.
"""

from __future__ import annotations

from collections.abc import Iterator
import dataclasses
import inspect
import os

from imu_planar_odom.core.algorithms import fast_frozen_init, PlanarState
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import NoiseModel, OdometryCovariance, yaw_rate_variance
from imu_planar_odom.core.tracker import PlanarTracker, Status, Update
from imu_planar_odom.ros.conversions import (fill_odometry, imu_messages, new_odometry,
                                             odometry_padding, SerializedOdometry)
from imu_planar_odom.ros.loopback import Loopback
from imu_planar_odom.ros.node import TrackerNode
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import simulate_scenario
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String


def _rows(name: str, rate_hz: float = 200.0) -> list[tuple[int, list, list]]:
    """Return a scenario's samples with a little jitter and drops, then bad input and a jump."""
    rec = simulate_scenario(name, Sampling(rate_hz=rate_hz, jitter=0.2, drop=0.02,
                                           seed=3)).recording
    rows = list(zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()))
    end = rows[-1][0]
    still = [0.0, 0.0, 9.81], [0.0, 0.0, 0.0]
    tail = [(end + 10**6, [float('nan'), 0.0, 9.81], [0.0, 0.0, 0.0]),
            (end + 2 * 10**6, *still),
            (end + 2 * 10**9, *still),  # a gap
            (end + 2 * 10**9 + 5 * 10**6, *still)]
    return rows + tail + rows[:400]  # the stamps jump back: calibration again


def _unpadded(data: bytes, odom_frame: str = 'odom', base_frame: str = 'base_link') -> bytes:
    """Return a serialised Odometry with its alignment padding zeroed (CDR leaves it open)."""
    out = bytearray(data)
    for start, end in odometry_padding(odom_frame, base_frame):
        out[4 + start:4 + end] = bytes(end - start)
    return bytes(out)


def _reference(rows: list, cfg: TrackerConfig, odom_frame: str = 'odom',
               base_frame: str = 'base_link') -> Iterator[tuple[Update, bytes, bytes]]:
    """
    Yield each pose Update with the fast path's serialised Odometry and the old way's.

    The old way: one message from ``new_odometry``, ``fill_odometry`` per pose, and the
    twist's yaw rate variance written after each calibration, as the node did; serialised by
    rclpy.
    """
    tracker = PlanarTracker(cfg)
    ref = new_odometry(odom_frame, base_frame)
    fast = SerializedOdometry(odom_frame, base_frame)
    for t, a, g in rows:
        u = tracker.step(t, *a, *g)
        if u.state is None:
            continue
        fill_odometry(ref, u.stamp_ns, u.state, u.var_xy, u.var_yaw, u.var_v, u.cov)
        data = fast.fill(u.stamp_ns, u.state, u.var_xy, u.var_yaw, u.var_v, u.cov)
        yield u, data, _unpadded(serialize_message(ref), odom_frame, base_frame)
        assert np.array_equal(fast.pose_covariance, ref.pose.covariance)
        if u.status is Status.CALIBRATED:
            w = yaw_rate_variance(NoiseModel.from_bias(tracker.bias, cfg.algorithm,
                                                       cfg.min_speed))
            ref.twist.covariance[35] = w
            fast.set_yaw_rate_variance(w)


@pytest.mark.parametrize('scenario,algorithm', [('stopgo', 1), ('stopgo', 3), ('loop', 2),
                                                ('wheel', 1)])
def test_serialized_odometry_equals_fill_odometry(scenario: str, algorithm: int) -> None:
    statuses = set()
    n = 0
    for u, fast, slow in _reference(_rows(scenario), TrackerConfig(algorithm=algorithm)):
        assert fast == slow, f'sample {n} ({u.status.value}) differs'
        statuses.add(u.status)
        n += 1
    assert n > 1000
    assert {Status.CALIBRATED, Status.INTEGRATED} <= statuses
    if scenario == 'stopgo':
        assert Status.STATIONARY in statuses


@pytest.mark.parametrize('odom_frame', ['', 'o', 'odom', 'map_odom', 'odometry/frame_x'])
@pytest.mark.parametrize('base_frame', ['b', 'base_link', 'robot/base_footprint'])
def test_serialized_odometry_for_any_frames(odom_frame: str, base_frame: str) -> None:
    """The diagonal form (no ``cov``) writes its four slots; a full one after it rewrites all."""
    ref = new_odometry(odom_frame, base_frame)
    fast = SerializedOdometry(odom_frame, base_frame)
    cov = OdometryCovariance(*(0.1 * k for k in range(1, 13)))
    s1 = PlanarState(1.0, 2.0, 0.5, 0.3, 0.1, 4.0, -0.2)
    s2 = PlanarState(1.5, -2.0, -3.0, 0.0, 0.0, 5.0, 0.0)
    calls = [(10, s1, 1.0, 2.0, 3.0, cov), (20, s1, 4.0, 5.0, 6.0, None),
             (30, s2, 4.0, 5.0, 6.0, cov), (40, s2, 7.0, 8.0, 9.0, None),
             (3 * 10**9 + 7, s2, 7.0, 8.0, 9.0, None), (50, s1, 0.0, 0.0, 0.0, cov),
             (60, s1, 0.0, 0.0, 0.0, cov)]
    for args in calls:
        fill_odometry(ref, *args)
        data = fast.fill(*args)
        assert data == _unpadded(serialize_message(ref), odom_frame, base_frame)
    assert deserialize_message(data, Odometry) == ref
    rows = _rows('stopgo')[:3000]
    assert all(a == b for _, a, b in _reference(rows, TrackerConfig(), odom_frame, base_frame))


def test_node_publishes_what_the_old_construction_did(ros_context: object) -> None:
    rec = simulate_scenario('stopgo', Sampling(rate_hz=100.0, seed=4)).recording
    rows = list(zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()))
    expected = [slow for _, _, slow in _reference(rows, TrackerConfig())]
    node = TrackerNode(context=ros_context,
                       parameter_overrides=[Parameter('imu_qos', value='reliable')])
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        h.feed(imu_messages(rec), expect=lambda n: n >= len(expected))
        got = [_unpadded(serialize_message(m)) for m in h.odom]
        assert len(got) == len(expected)
        first_bad = next((k for k, (a, b) in enumerate(zip(got, expected)) if a != b), None)
        assert first_bad is None, f'Odometry {first_bad} differs from the old construction'
        assert node.status_counts()['stationary'] > 0
    finally:
        h.close()
        node.destroy_node()


def _twin(cls: type) -> type:
    """Return a frozen dataclass with ``cls``'s fields and the ``__init__`` dataclass writes."""
    fields = [(f.name, f.type, dataclasses.field(default=f.default))
              if f.default is not dataclasses.MISSING else (f.name, f.type)
              for f in dataclasses.fields(cls)]
    return dataclasses.make_dataclass(f'{cls.__name__}Twin', fields, frozen=True)


@pytest.mark.parametrize('cls,args,kwargs', [
    (PlanarState, (), {}),
    (PlanarState, (1.0, 2.0), {'d': 3.0}),
    (PlanarState, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0), {}),
    (OdometryCovariance, tuple(float(k) for k in range(12)), {}),
    (OdometryCovariance, (), {f.name: np.arange(3.0) + k
                              for k, f in enumerate(dataclasses.fields(OdometryCovariance))}),
    (Update, (Status.GAP, 5), {'gap_s': 2.5, 'message': 'gap'}),
    (Update, (Status.INTEGRATED, 7, PlanarState(1.0), 0.1, 0.2, 0.3), {'stop': 'end'}),
])
def test_fast_frozen_init_is_the_dataclass_init(cls: type, args: tuple, kwargs: dict) -> None:
    twin = _twin(cls)
    assert inspect.signature(cls) == inspect.signature(twin)
    fast, slow = cls(*args, **kwargs), twin(*args, **kwargs)
    assert list(vars(fast)) == list(vars(slow))
    for name in vars(slow):
        a, b = getattr(fast, name), getattr(slow, name)
        assert a is b
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.stamp_ns = 3
    if cls is not OdometryCovariance or not kwargs:
        assert fast == cls(*args, **kwargs) and hash(fast) == hash(cls(*args, **kwargs))
    with pytest.raises(TypeError):
        cls(*args, no_such_field=1, **kwargs)


def test_fast_frozen_init_refuses_what_it_cannot_copy() -> None:
    @dataclasses.dataclass
    class Mutable:
        x: float = 0.0

    @dataclasses.dataclass(frozen=True)
    class WithPostInit:
        x: float = 0.0

        def __post_init__(self) -> None:
            pass

    @dataclasses.dataclass(frozen=True)
    class WithFactory:
        x: list = dataclasses.field(default_factory=list)

    for cls in (Mutable, WithPostInit, WithFactory):
        with pytest.raises(TypeError):
            fast_frozen_init(cls)


def test_status_is_hashed_by_identity() -> None:
    counts = dict.fromkeys(Status, 0)
    for s in (Status.GAP, Status.GAP, Status.INTEGRATED):
        counts[s] += 1
    assert counts[Status.GAP] == 2 and counts[Status('integrated')] == 1
    assert all(hash(s) == object.__hash__(s) for s in Status)


class _Log:
    """A stand-in logger that keeps the warnings."""

    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str, **_: object) -> None:
        self.warnings.append(text)

    def info(self, text: str, **_: object) -> None:
        pass

    error = info


def test_the_graph_check_logs_endpoints_of_another_type_once(ros_context: object) -> None:
    node = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('diagnostic_period', value=60.0)])
    log = _Log()
    node.get_logger = lambda: log
    h = Loopback(ros_context, [node], imu_topic='imu_loopback')
    # A participant of its own: Fast DDS refuses two types on one topic in one participant.
    other_ctx = Context()
    rclpy.init(context=other_ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    other = Node('other_types', context=other_ctx)
    try:
        other.create_publisher(String, 'imu', 10)
        other.create_subscription(String, 'odom', lambda m: None, 10)

        def warned() -> bool:
            node.diagnostics()
            return (any('publisher on /imu has type std_msgs/msg/String' in w
                        for w in log.warnings)
                    and any('subscriber of /odom has type std_msgs/msg/String' in w
                            for w in log.warnings))

        h.spin_until(warned, 'the warnings about the String endpoints')
        node.diagnostics()
        assert len(log.warnings) == 2, log.warnings
        # Another type is not an incompatible QoS.
        assert node.diagnostics()[2]['incompatible QoS publishers'] == 0
    finally:
        other.destroy_node()
        rclpy.try_shutdown(context=other_ctx)
        h.close()
        node.destroy_node()


def test_the_graph_check_logs_an_incompatible_subscriber_once(ros_context: object) -> None:
    node = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('imu_qos', value='reliable'), Parameter('diagnostic_period', value=60.0)])
    log = _Log()
    node.get_logger = lambda: log
    h = Loopback(ros_context, [node])
    try:
        # Only the waitables rclpy gives every node (its parameter-events publisher's QoS
        # event handlers): none of the tracker's own entities has any.
        assert len(list(node.waitables)) <= 2
        latched = QoSProfile(depth=1, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=QoSReliabilityPolicy.RELIABLE)
        h.node.create_subscription(Path, 'path', lambda m: None, latched)

        def warned() -> bool:
            node.diagnostics()
            return any('subscriber of /path' in w for w in log.warnings)

        h.spin_until(warned, 'the warning about the transient-local Path subscriber')
        node.diagnostics()
        assert sum('subscriber of /path' in w for w in log.warnings) == 1, log.warnings
        assert 'transient local' in ' '.join(log.warnings)
        assert node.diagnostics()[2]['incompatible QoS publishers'] == 0
    finally:
        h.close()
        node.destroy_node()
