"""
The tracker's rows of the bad-input matrix in docs/operations.md, through the node in-process.

Each case injects bad messages into a clean simulated stream (rest, then a loop) and checks
what docs/operations.md says: dropped and counted (the pose ends exactly where it ends
without them), not integrated across, or calibration again; never a crash, never a corrupted
pose.
"""

from __future__ import annotations

from dataclasses import replace
import math

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.ros.conversions import fill_imu, imu_messages, new_imu, stamp_to_ns
from imu_planar_odom.ros.loopback import Loopback
from imu_planar_odom.ros.node import TrackerNode
from imu_planar_odom.sim.motion import loop, SensorErrors, simulate
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

ERRORS = SensorErrors(accel_bias=(0.05, -0.04, 0.1), gyro_bias=(0.001, -0.002, 0.006),
                      accel_noise=0.01, gyro_noise=0.002)
FIELDS = ['ax', 'ay', 'az', 'wx', 'wy', 'wz']


def bad(stamp_ns: int, accel: tuple = (0.0, 0.0, 9.81), gyro: tuple = (0.0, 0.0, 0.0),
        frame: str = 'imu_link') -> Imu:
    return fill_imu(new_imu(frame), stamp_ns, accel, gyro)


def run(ctx: object, msgs: list[Imu]) -> tuple[TrackerNode, Loopback]:
    node = TrackerNode(context=ctx, parameter_overrides=[
        Parameter('imu_qos', value='reliable'), Parameter('diagnostic_period', value=60.0)])
    h = Loopback(ctx, [node])
    h.wait_matched()
    h.feed(msgs)
    h.spin_until(lambda: node.received == len(msgs), 'every message')
    return node, h


#: Samples of the clean stream: its rest and the first seconds of the loop, past every place a
#: case damages (up to 800) by 200 samples.
CLEAN_SAMPLES = 1000


@pytest.fixture(scope='module')
def clean() -> tuple:
    full, _ = simulate(loop(), errors=ERRORS, seed=11)
    n = CLEAN_SAMPLES
    rec = replace(full, stamp_ns=full.stamp_ns[:n], accel=full.accel[:n], gyro=full.gyro[:n])
    assert rec.stamp_ns[700] > full.stamp_ns[0] + 3_000_000_000  # k = 700 lies in the motion
    ref = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory
    assert ref.v[700] > 0.05
    return rec, list(imu_messages(rec)), ref


def ends_like(h: Loopback, ref: object) -> None:
    h.spin_until(lambda: h.odom and stamp_to_ns(h.odom[-1].header.stamp) == int(
        ref.stamp_ns[-1]), 'the last Odometry')
    p = h.odom[-1].pose.pose.position
    assert math.hypot(p.x - ref.x[-1], p.y - ref.y[-1]) < 1e-9


@pytest.mark.parametrize('field', FIELDS)
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_nan_or_inf_in_any_used_field_is_dropped(ros_context: object, clean: tuple,
                                                 field: str, value: float) -> None:
    rec, msgs, ref = clean
    k = 700  # while moving
    vals = [0.0, 0.0, 9.81, 0.0, 0.0, 0.0]
    vals[FIELDS.index(field)] = value
    t = (int(rec.stamp_ns[k]) + int(rec.stamp_ns[k + 1])) // 2
    node, h = run(ros_context, msgs[:k + 1] + [bad(t, vals[:3], vals[3:])] + msgs[k + 1:])
    try:
        ends_like(h, ref)
        assert node.status_counts()['non_finite'] == 1
    finally:
        h.close()
        node.destroy_node()


def test_a_zero_stamp_is_dropped_not_taken_for_a_jump(ros_context: object, clean: tuple) -> None:
    rec, msgs, ref = clean
    node, h = run(ros_context, msgs[:700] + [bad(0)] + msgs[700:])
    try:
        ends_like(h, ref)
        c = node.status_counts()
        assert c['zero_stamp'] == 1 and c['time_jump'] == 0 and c['calibrated'] == 1
    finally:
        h.close()
        node.destroy_node()


@pytest.mark.parametrize('how', ['repeated', 'backwards'])
def test_a_stamp_repeated_or_going_back_is_dropped(ros_context: object, clean: tuple,
                                                   how: str) -> None:
    rec, msgs, ref = clean
    t = int(rec.stamp_ns[699]) if how == 'repeated' else int(rec.stamp_ns[650])
    node, h = run(ros_context, msgs[:700] + [bad(t)] + msgs[700:])
    try:
        ends_like(h, ref)
        assert node.status_counts()['not_after'] == 1
    finally:
        h.close()
        node.destroy_node()


def test_a_gap_beyond_max_dt_is_not_integrated_across(ros_context: object, clean: tuple) -> None:
    rec, msgs, _ = clean
    cut = list(range(700, 800))  # 1 s of a 100 Hz stream missing: > max_dt 0.5 s
    kept = np.setdiff1d(np.arange(len(msgs)), cut)
    ref = track_arrays(rec.stamp_ns[kept], rec.accel[kept], rec.gyro[kept],
                       TrackerConfig()).trajectory
    node, h = run(ros_context, [msgs[i] for i in kept])
    try:
        ends_like(h, ref)
        _, _, v = node.diagnostics()
        assert v['dropped gap'] == 1 and v['last gap [s]'] == pytest.approx(1.01, abs=0.011)
    finally:
        h.close()
        node.destroy_node()


def test_a_jump_back_beyond_time_jump_reset_calibrates_again(ros_context: object,
                                                             clean: tuple) -> None:
    rec, msgs, _ = clean
    again = list(imu_messages(rec))  # the bag loops: the same stamps again
    node, h = run(ros_context, msgs + again)
    try:
        c = node.status_counts()
        assert c['time_jump'] == 1 and c['calibrated'] == 2
        ref = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory
        ends_like(h, ref)  # the second lap, from the origin again: the same end
    finally:
        h.close()
        node.destroy_node()


def test_all_zero_messages_never_calibrate(ros_context: object) -> None:
    t0 = 1_700_000_000_000_000_000
    msgs = [bad(t0 + k * 10_000_000, (0.0, 0.0, 0.0)) for k in range(300)]
    node, h = run(ros_context, msgs)
    try:
        level, message, v = node.diagnostics()
        assert node.tracker.bias is None and v['state'] == 'calibrating'
        assert level == 2 and 'no gravity in the accelerometer' in message
        assert v['dropped face_down'] > 0 and not h.odom
    finally:
        h.close()
        node.destroy_node()
