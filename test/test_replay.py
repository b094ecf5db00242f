"""``replay --rate 0`` into a live node ends on the pose ``track`` computes from the same bag."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time

from imu_planar_odom.cli.track import main as track_main
from imu_planar_odom.io.bag_writer import write_imu_bag
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
from imu_planar_odom.ros.node import TrackerNode
from imu_planar_odom.sim.motion import loop, SensorErrors, simulate
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

ERRORS = SensorErrors(accel_bias=(0.05, -0.04, 0.1), gyro_bias=(0.001, -0.002, 0.006),
                      accel_noise=0.01, gyro_noise=0.002)
HANG_GUARD_S = 120.0


def _replay(bag: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'imu_planar_odom.cli.replay', str(bag),
                             *args], env=dict(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def replay_into_node(ctx: object, bag: Path, n: int, params: dict[str, object],
                     *args: str) -> tuple[TrackerNode, str]:
    """Run ``replay`` as a process into an in-process node; return the node once all arrived."""
    overrides = [Parameter('imu_qos', value='reliable')]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    node = TrackerNode(context=ctx, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    proc = _replay(bag, *args)
    deadline = time.monotonic() + HANG_GUARD_S
    try:
        while proc.poll() is None or node.tracker.counters.received < n:
            assert time.monotonic() < deadline, 'replay did not deliver every message'
            if proc.poll() is not None and proc.returncode != 0:
                break
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        if proc.poll() is None:
            proc.kill()
    out = proc.communicate()[0]
    assert proc.returncode == 0, out
    return node, out


@pytest.fixture
def sim_bag(tmp_path: Path) -> tuple[Path, int]:
    rec, _ = simulate(loop(), errors=ERRORS, seed=12)
    bag = tmp_path / 'loop_bag'
    write_imu_bag(bag, rec)
    return bag, len(rec)


@pytest.mark.parametrize('algorithm', ['1', '2'])
@pytest.mark.slow
def test_replay_rate0_node_pose_equals_track(ros_context: object, tmp_path: Path,
                                             sim_bag: tuple[Path, int], algorithm: str) -> None:
    bag, n = sim_bag
    traj_csv = tmp_path / 'traj.csv'
    assert track_main([str(bag), '--algorithm', algorithm, '-o', str(traj_csv),
                       '--quiet']) == 0
    traj = read_trajectory_csv(traj_csv)
    node, out = replay_into_node(ros_context, bag, n, {'algorithm': int(algorithm)},
                                 '--rate', '0')
    try:
        state = node.tracker.state
        c = node.tracker.counters
        assert c.received == n and c.integrated + c.calibrations + c.stationary == len(traj['t'])
        assert abs(state.x - traj['x'][-1]) < 1e-6 and abs(state.y - traj['y'][-1]) < 1e-6
        assert abs(state.yaw - traj['yaw'][-1]) < 1e-6 and abs(state.d - traj['d'][-1]) < 1e-6
        assert np.hypot(traj['x'][-1], traj['y'][-1]) < 0.2  # the loop closes
        assert f'replayed {n} messages' in out
    finally:
        node.destroy_node()


@pytest.mark.slow
def test_replay_timed_delivers_in_order(ros_context: object, tmp_path: Path) -> None:
    rec, _ = simulate(loop(), errors=ERRORS, seed=2, rest_s=1.2, rest_after_s=0.0)
    short = type(rec)(stamp_ns=rec.stamp_ns[:200], accel=rec.accel[:200],
                      gyro=rec.gyro[:200], source_format='simulated')
    bag = tmp_path / 'short_bag'
    write_imu_bag(bag, short)
    node, out = replay_into_node(ros_context, bag, 200, {}, '--rate', '20')
    try:
        c = node.tracker.counters
        assert c.received == 200 and c.not_after == 0 and c.calibrations == 1
        assert 'rate 20x' in out
    finally:
        node.destroy_node()


def test_replay_refuses_bad_input(tmp_path: Path) -> None:
    proc = _replay(tmp_path / 'missing_bag')
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode == 2 and out.startswith('error: ') and 'missing_bag' in out
    proc = _replay(tmp_path, '--rate', '-1')
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode == 2 and '--rate' in out


def test_replay_rate0_without_subscriber_fails(tmp_path: Path,
                                               sim_bag: tuple[Path, int]) -> None:
    bag, _ = sim_bag
    proc = _replay(bag, '--rate', '0', '--wait', '0.5', '--ros-args', '-r', 'imu:=/nobody')
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode == 1 and 'no subscriber on /nobody' in out


@pytest.mark.slow
def test_replay_rate0_refuses_a_best_effort_subscriber(ros_context: object,
                                                       sim_bag: tuple[Path, int]) -> None:
    # The tracker's default imu_qos (sensor_data) would silently lose most of a fast replay.
    bag, _ = sim_bag
    node = TrackerNode(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    proc = _replay(bag, '--rate', '0')
    deadline = time.monotonic() + HANG_GUARD_S
    try:
        while proc.poll() is None:
            assert time.monotonic() < deadline, 'replay did not stop'
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    out = proc.communicate()[0]
    assert proc.returncode == 1 and 'best effort' in out and 'imu_qos:=reliable' in out


def test_malformed_ros_args_give_one_error_line(tmp_path: Path) -> None:
    for module in ('replay', 'tracker'):
        args = [str(tmp_path)] if module == 'replay' else []
        out = subprocess.run([sys.executable, '-m', f'imu_planar_odom.cli.{module}', *args,
                              '--ros-args', '-p', 'algorithm'], capture_output=True, text=True,
                             timeout=60, check=False)
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: bad --ros-args'), out.stderr
