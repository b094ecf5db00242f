"""The tracker node in-process: synthetic Imu in, Odometry and Path out, against ground truth."""

from __future__ import annotations

import math
from pathlib import Path

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.core.tracker import Status
from imu_planar_odom.io.path_buffer import capped
from imu_planar_odom.ros.conversions import imu_messages, quaternion_to_yaw, stamp_to_ns
from imu_planar_odom.ros.errors import StartupError
from imu_planar_odom.ros.loopback import Loopback
from imu_planar_odom.ros.node import TrackerNode
from imu_planar_odom.sim.motion import circle, SensorErrors, simulate, straight
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

ERRORS = SensorErrors(accel_bias=(0.05, -0.04, 0.1), gyro_bias=(0.001, -0.002, 0.006),
                      accel_noise=0.01, gyro_noise=0.002)


def _node(ctx: object, **params: object) -> TrackerNode:
    overrides = [Parameter('imu_qos', value='reliable')]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return TrackerNode(context=ctx, parameter_overrides=overrides)


def _pose(msg) -> tuple[int, float, float, float]:
    p = msg.pose.pose
    return stamp_to_ns(msg.header.stamp), p.position.x, p.position.y, quaternion_to_yaw(
        p.orientation)


@pytest.mark.parametrize('algorithm', [1, 2, 3])
@pytest.mark.parametrize('scenario', ['straight', 'circle'])
def test_odometry_matches_truth_and_offline(ros_context: object, algorithm: int,
                                            scenario: str) -> None:
    motion = straight() if scenario == 'straight' else circle(radius=0.5, v_max=0.5, turns=1.0)
    rec, truth = simulate(motion, errors=ERRORS, seed=algorithm)
    offline = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                           TrackerConfig(algorithm=algorithm)).trajectory
    node = _node(ros_context, algorithm=algorithm)
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        h.feed(imu_messages(rec), expect=lambda n: n >= len(offline))
        got = np.array([_pose(m) for m in h.odom])
        assert len(got) == len(offline)
        stamps = np.array([stamp_to_ns(m.header.stamp) for m in h.odom], dtype=np.int64)
        assert np.array_equal(stamps, offline.stamp_ns)
        assert np.allclose(got[:, 1], offline.x, atol=1e-9)
        assert np.allclose(got[:, 2], offline.y, atol=1e-9)
        last = h.odom[-1]
        assert last.header.frame_id == 'odom' and last.child_frame_id == 'base_link'
        i = np.searchsorted(truth.stamp_ns, stamps[-1])
        err = math.hypot(got[-1, 1] - truth.x[i], got[-1, 2] - truth.y[i])
        if algorithm in (1, 3):
            assert err < 0.05
            yaw_err = math.remainder(got[-1, 3] - truth.yaw[i], 2 * math.pi)
            assert abs(yaw_err) < 0.05
        else:
            assert err < (0.3 if scenario == 'straight' else 1.5)
        # The node publishes the covariance the offline pipeline computes, full x-y-yaw block.
        from imu_planar_odom.ros.odometry_layout import odometry_covariances
        pose_cov, twist_cov = odometry_covariances(offline.cov)
        assert np.allclose(np.array(last.pose.covariance), pose_cov[-1], rtol=1e-9, atol=0)
        assert np.allclose(np.array(last.twist.covariance), twist_cov[-1], rtol=1e-9, atol=0)
        cov = np.array(last.pose.covariance).reshape(6, 6)
        assert cov[0, 0] > 0 and cov[1, 1] > 0 and cov[5, 5] > 0
        assert np.array_equal(cov, cov.T)
    finally:
        h.close()
        node.destroy_node()


def test_worked_example_signs_through_the_node(ros_context: object) -> None:
    # Turning left (w_z > 0) at constant speed: a phone with +y forward reads a_x < 0, and the
    # pose drifts toward odom +y.
    rec, truth = simulate(circle(radius=2.0, v_max=1.0, turns=0.1), seed=0)
    moving = rec.gyro[:, 2] > 0.4
    assert np.all(rec.accel[moving, 0] < 0)
    node = _node(ros_context)
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        n_out = len(track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory)
        h.feed(imu_messages(rec), expect=lambda n: n >= n_out)
        _, x, y, yaw = _pose(h.odom[-1])
        assert x > 0 and y > 0 and yaw > 0
        assert y == pytest.approx(truth.y[-1], abs=0.02)
        assert h.odom[-1].twist.twist.angular.z == pytest.approx(0.0, abs=0.05)
    finally:
        h.close()
        node.destroy_node()


def test_path_is_bounded_and_decimated(ros_context: object) -> None:
    rec, _ = simulate(circle(radius=0.22, v_max=1.0, turns=5.0), errors=ERRORS, seed=9)
    node = _node(ros_context, path_max_poses=40, path_min_distance=0.02, path_period=0.05)
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        n_out = len(track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory)
        h.feed(imu_messages(rec), expect=lambda n: n >= n_out)
        last_stamp = h.odom[-1].header.stamp
        h.spin_until(lambda: h.paths and h.paths[-1].header.stamp == last_stamp, 'final path')
        assert all(len(p.poses) <= 40 for p in h.paths)
        final = h.paths[-1]
        assert final.header.frame_id == 'odom' and len(final.poses) >= 20
        stamps = [stamp_to_ns(p.header.stamp) for p in final.poses]
        assert stamps == sorted(stamps)
        # The capped path still spans the whole run: first pose at the start, last at the end.
        assert stamps[0] == stamp_to_ns(h.odom[0].header.stamp)
        assert stamps[-1] == stamp_to_ns(last_stamp)
    finally:
        h.close()
        node.destroy_node()


def test_reset_service_recalibrates(ros_context: object) -> None:
    rec, _ = simulate(straight(), errors=ERRORS, seed=4)
    node = _node(ros_context)
    h = Loopback(ros_context, [node])
    client = h.node.create_client(Trigger, '/tracker/reset')
    try:
        h.wait_matched()
        h.spin_until(client.service_is_ready, 'the reset service')
        half = list(imu_messages(rec))[:500]
        h.feed(half, expect=lambda n: n >= 400)
        assert node.tracker.calibrated and h.odom[-1].pose.pose.position.x > 0.1
        future = client.call_async(Trigger.Request())
        h.spin_until(future.done, 'the reset response')
        assert future.result().success
        assert not node.tracker.calibrated
        count = len(h.odom)
        # A fresh rest after the reset: calibration again, starting from the origin.
        rest, _ = simulate(straight(), errors=ERRORS, seed=5,
                           start_ns=int(rec.stamp_ns[499]) + 10_000_000)
        h.feed(list(imu_messages(rest))[:150], expect=lambda n: n > count)
        first = h.odom[count].pose.pose.position
        assert (first.x, first.y) == (0.0, 0.0)
    finally:
        h.close()
        node.destroy_node()


def test_bad_algorithm_refused_at_start_and_live(ros_context: object) -> None:
    with pytest.raises(StartupError, match='algorithm'):
        _node(ros_context, algorithm=4)
    with pytest.raises(StartupError, match='forward_axis'):
        _node(ros_context, forward_axis='z')
    with pytest.raises(StartupError, match='tf2_ros'):
        _node(ros_context, publish_tf=True)
    node = _node(ros_context)
    try:
        result = node.set_parameters([Parameter('algorithm', value=5)])[0]
        assert not result.successful and 'algorithm' in result.reason
        result = node.set_parameters([Parameter('forward_axis', value='up')])[0]
        assert not result.successful and 'forward_axis' in result.reason
        result = node.set_parameters([Parameter('imu_qos', value='sensor_data')])[0]
        assert not result.successful  # read-only
        assert node.get_parameter('algorithm').value == 1
        result = node.set_parameters([Parameter('algorithm', value=2)])[0]
        assert result.successful and node.tracker.cfg.algorithm == 2
    finally:
        node.destroy_node()


def test_status_is_hashed_by_identity() -> None:
    # The node counts every message by status in a dict keyed by Status.
    counts = dict.fromkeys(Status, 0)
    for s in (Status.GAP, Status.GAP, Status.INTEGRATED):
        counts[s] += 1
    assert counts[Status.GAP] == 2 and counts[Status('integrated')] == 1
    assert all(hash(s) == object.__hash__(s) for s in Status)


def test_path_cap_keeps_the_start_and_the_newest() -> None:
    poses = list(range(1500))
    for cap in (3, 7, 100, 1000):
        out = capped(poses, cap)
        assert len(out) < cap and out[0] == 0 and out[-1] == 1499
        assert out == sorted(out)
    assert capped([0, 1], 3) == [0, 1]


def test_lowering_path_max_poses_live_keeps_the_start(ros_context: object) -> None:
    rec, _ = simulate(circle(radius=0.3, v_max=0.6, turns=3.0), errors=ERRORS, seed=3)
    node = _node(ros_context, path_min_distance=0.0, path_max_poses=5000)
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        n_out = len(track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory)
        h.feed(imu_messages(rec), expect=lambda n: n >= n_out)
        assert node.set_parameters([Parameter('path_max_poses', value=20)])[0].successful
        last_stamp = h.odom[-1].header.stamp
        h.spin_until(lambda: h.paths and len(h.paths[-1].poses) <= 20, 'the capped path')
        poses = h.paths[-1].poses
        assert len(poses) <= 20
        assert stamp_to_ns(poses[0].header.stamp) == int(offline_first_stamp(rec))
        assert poses[-1].header.stamp == last_stamp
    finally:
        h.close()
        node.destroy_node()


def offline_first_stamp(rec: object) -> int:
    """Return the stamp of the first published pose (the calibration instant), ns."""
    return int(track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                            TrackerConfig()).trajectory.stamp_ns[0])


@pytest.mark.slow
def test_loopback_keeps_up_with_a_kilohertz_recording() -> None:
    # 8001 messages published from the thread that also spins the node: without flow control
    # the keep-all queues fill and messages are lost (this once timed out at 8001).
    from imu_planar_odom.sim.phone import Sampling
    from imu_planar_odom.sim.scenarios import simulate_scenario
    from imu_planar_odom.ros.loopback import run_node_on_recording
    rec = simulate_scenario('straight', Sampling(rate_hz=1000.0)).recording
    run = run_node_on_recording(rec)
    offline = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory
    assert run.counters['received'] == len(rec)
    assert np.array_equal(run.stamp_ns, offline.stamp_ns)
    assert np.allclose(run.x, offline.x, atol=1e-9) and np.allclose(run.y, offline.y, atol=1e-9)


def test_stationary_topic_and_bias_file(ros_context: object, tmp_path: Path) -> None:
    # Stop-and-go: ~/stationary goes true at the rest after calibration, then alternates
    # with the five pushes; it is transient local, so a late subscriber still gets the state.
    from imu_planar_odom.sim.phone import Sampling
    from imu_planar_odom.sim.scenarios import simulate_scenario
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from std_msgs.msg import Bool
    rec = simulate_scenario('stopgo', Sampling(seed=3)).recording
    biases = tmp_path / 'biases.yaml'
    node = _node(ros_context, bias_file=str(biases))
    h = Loopback(ros_context, [node])
    latched = QoSProfile(depth=1, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=QoSReliabilityPolicy.RELIABLE)
    seen: list[bool] = []
    h.node.create_subscription(Bool, 'tracker/stationary', lambda m: seen.append(m.data),
                               latched)
    try:
        h.wait_matched()
        c = node.tracker.counters
        h.feed(imu_messages(rec), taken=lambda: c.received,
               expect=lambda n: n >= c.integrated + c.calibrations + c.stationary)
        h.spin_until(lambda: len(seen) >= 11, 'the stationary transitions')
        assert seen[:11] == [True, False] * 5 + [True]
        late: list[bool] = []
        h.node.create_subscription(Bool, 'tracker/stationary', lambda m: late.append(m.data),
                                   latched)
        h.spin_until(lambda: late, 'the latched state for a late subscriber')
        assert late == [True]
        assert biases.exists()  # written at the calibration and after each stop
    finally:
        h.close()
        node.destroy_node()
    # A node told to use the file starts at its first sample, without a rest window.
    from imu_planar_odom.io.bias_file import read_bias_file
    saved = read_bias_file(biases, '+y')
    node = _node(ros_context, bias_file=str(biases), use_bias_file=True)
    try:
        assert node.tracker.step(*imu_values_of(rec, 0)).status is Status.CALIBRATED
        assert node.tracker.bias.a_fwd == saved.a_fwd
    finally:
        node.destroy_node()
    with pytest.raises(StartupError, match='forward_axis'):
        _node(ros_context, bias_file=str(biases), use_bias_file=True, forward_axis='+x')
    with pytest.raises(StartupError, match='bias_file is empty'):
        _node(ros_context, use_bias_file=True)


def imu_values_of(rec: object, k: int) -> tuple:
    """Return sample ``k`` of a recording as the tracker's step arguments."""
    return (int(rec.stamp_ns[k]), *rec.accel[k].tolist(), *rec.gyro[k].tolist())


def test_live_node_with_zupt_ends_the_stop_and_go_line_within_2_cm() -> None:
    # The drift-control target, through DDS and the real node with its default parameters.
    from imu_planar_odom.io.bag_reader import read_imu_bag
    from imu_planar_odom.ros.loopback import run_node_on_recording
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'stopgo'
    run = run_node_on_recording(read_imu_bag(bag).recording)
    assert math.hypot(run.x[-1] - 5.0, run.y[-1]) < 0.02
    assert run.counters['stops'] == 5


class _Log:
    """A stand-in logger that keeps the warnings."""

    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str, **_: object) -> None:
        self.warnings.append(text)

    def info(self, text: str, **_: object) -> None:
        pass

    error = info


def _path_rows(msg) -> tuple[np.ndarray, np.ndarray]:
    """Return the stamps (ns) and the (x, y, yaw) rows of a Path message's poses."""
    stamps = np.array([stamp_to_ns(p.header.stamp) for p in msg.poses], dtype=np.int64)
    rows = np.array([(p.pose.position.x, p.pose.position.y,
                      quaternion_to_yaw(p.pose.orientation)) for p in msg.poses])
    return stamps, rows


def _assert_path_is_smoothed(msg, offline: object) -> None:
    """Check a Path against the offline smoothed track at its pose stamps (1e-6 m)."""
    stamps, rows = _path_rows(msg)
    at = np.searchsorted(offline.stamp_ns, stamps)
    assert np.array_equal(offline.stamp_ns[at], stamps)
    assert np.allclose(rows[:, 0], offline.x_smoothed[at], rtol=0, atol=1e-6)
    assert np.allclose(rows[:, 1], offline.y_smoothed[at], rtol=0, atol=1e-6)
    yaw_err = np.remainder(rows[:, 2] - offline.yaw[at] + math.pi, 2 * math.pi) - math.pi
    assert np.allclose(yaw_err, 0.0, atol=1e-9)


@pytest.mark.parametrize('scenario, algorithm, tilt', [
    ('stopgo', 1, False), ('stopgo', 3, False), ('handpush', 3, True)])
@pytest.mark.parametrize('pose_correction', [True, False])
def test_path_is_republished_smoothed_at_each_stop(ros_context: object, scenario: str,
                                                   algorithm: int, tilt: bool,
                                                   pose_correction: bool) -> None:
    # Stop-and-go, and a hand's pushes with tilt tracking: each stop corrects the segment
    # before it. The Path follows the offline smoothed track (republished at once at each
    # stop, not only at the period), while the Odometry stays the offline x, y (moved at the
    # stops only with zupt_pose_correction).
    from imu_planar_odom.core.tracker import PlanarTracker
    from imu_planar_odom.sim.phone import Sampling
    from imu_planar_odom.sim.scenarios import simulate_scenario
    rec = simulate_scenario(scenario, Sampling(seed=3)).recording
    cfg = TrackerConfig(algorithm=algorithm, zupt_pose_correction=pose_correction,
                        tilt_tracking=tilt)
    offline = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, cfg).trajectory
    tracker = PlanarTracker(cfg)
    corrected = [u.stamp_ns for t, a, g in zip(rec.stamp_ns.tolist(), rec.accel.tolist(),
                                               rec.gyro.tolist())
                 if (u := tracker.step(t, *a, *g)).smoothed is not None]
    assert len(corrected) >= 4
    # A period that never comes during the run: every Path is a stop's republication.
    node = _node(ros_context, algorithm=algorithm, zupt_pose_correction=pose_correction,
                 path_period=3600.0, tilt_tracking=tilt)
    h = Loopback(ros_context, [node])
    try:
        h.wait_matched()
        c = node.tracker.counters
        h.feed(imu_messages(rec), taken=lambda: c.received, expect=lambda n: n >= len(offline))
        h.spin_until(lambda: h.paths and stamp_to_ns(h.paths[-1].header.stamp) == corrected[-1],
                     'the Path republished at the last stop')
        assert [stamp_to_ns(p.header.stamp) for p in h.paths] == corrected
        for msg in h.paths:
            _assert_path_is_smoothed(msg, offline)
        stamps = np.array([stamp_to_ns(m.header.stamp) for m in h.odom], dtype=np.int64)
        assert np.array_equal(stamps, offline.stamp_ns)
        got = np.array([_pose(m)[1:3] for m in h.odom])
        assert np.allclose(got[:, 0], offline.x, rtol=0, atol=1e-6)
        assert np.allclose(got[:, 1], offline.y, rtol=0, atol=1e-6)
        # The period's Path ends at the current pose, smoothed as well.
        assert node.set_parameters([Parameter('path_period', value=0.01)])[0].successful
        last_stamp = h.odom[-1].header.stamp
        h.spin_until(lambda: h.paths[-1].header.stamp == last_stamp, 'the final Path')
        final = h.paths[-1]
        _assert_path_is_smoothed(final, offline)
        assert final.poses[-1].header.stamp == last_stamp
        assert len(final.poses) >= 100
        # The smoothing moved the Path away from the Odometry at the same stamps.
        stamps, rows = _path_rows(final)
        at = np.searchsorted(offline.stamp_ns, stamps)
        assert np.abs(rows[:, :2] - np.stack([offline.x[at], offline.y[at]], 1)).max() > 5e-3
    finally:
        h.close()
        node.destroy_node()
