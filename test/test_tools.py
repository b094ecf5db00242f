"""The carried demo bag, ``simulate`` and ``demo`` end to end."""

from __future__ import annotations

from pathlib import Path

from imu_planar_odom.cli.demo import DEMO_BAG, DEMO_SEED, main as demo_main
from imu_planar_odom.cli.simulate import main as simulate_main
from imu_planar_odom.cli.track import main as track_main
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_carried_demo_bag_is_the_simulated_loop(tmp_path: Path) -> None:
    out = tmp_path / DEMO_BAG.name
    assert simulate_main(['loop', '-o', str(out), '--seed', str(DEMO_SEED)]) == 0
    carried = ROOT / DEMO_BAG / f'{DEMO_BAG.name}.mcap'
    assert carried.read_bytes() == (out / f'{DEMO_BAG.name}.mcap').read_bytes()


def test_simulate_truth_scores_track(tmp_path: Path) -> None:
    bag, truth_csv, traj_csv = tmp_path / 'wheel', tmp_path / 'truth.csv', tmp_path / 't.csv'
    assert simulate_main(['wheel', '-o', str(bag), '--truth', str(truth_csv)]) == 0
    assert simulate_main(['wheel', '-o', str(bag)]) == 2  # exists, no --force
    assert track_main([str(bag), '-o', str(traj_csv), '--quiet']) == 0
    truth, traj = read_trajectory_csv(truth_csv), read_trajectory_csv(traj_csv)
    idx = np.searchsorted(truth['t'], traj['t'])
    err = np.hypot(traj['x'] - truth['x'][idx], traj['y'] - truth['y'][idx])
    assert err.max() < 0.1  # ten turns of the 22 cm wheel, biases removed at rest
    assert traj['d'][-1] == pytest.approx(truth['d'][-1], rel=0.02)


def test_demo_runs_the_node_and_draws(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert demo_main(['--bag', str(ROOT / DEMO_BAG), '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert 'node: calibrated: bias a_fwd=' in out and 'Algorithm 1 matches the node to' in out
    assert (tmp_path / 'trajectory.png').stat().st_size > 10_000
    assert (tmp_path / 'speed_heading.png').stat().st_size > 10_000


def test_track_runs_without_rclpy(tmp_path: Path) -> None:
    import subprocess
    import sys
    script = ('import sys\n'
              "for m in ('rclpy', 'sensor_msgs', 'nav_msgs'):\n"
              '    sys.modules[m] = None\n'
              'from imu_planar_odom.cli.track import main\n'
              f"sys.exit(main([{str(ROOT / DEMO_BAG)!r}, '-o', {str(tmp_path / 't.csv')!r}]))\n")
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert 'algorithm 1:' in out.stdout and (tmp_path / 't.csv').exists()


def test_track_output_has_ordinary_permissions(tmp_path: Path) -> None:
    import os
    old = os.umask(0o022)
    try:
        assert track_main([str(ROOT / DEMO_BAG), '-o', str(tmp_path / 't.csv'), '--quiet']) == 0
    finally:
        os.umask(old)
    assert (tmp_path / 't.csv').stat().st_mode & 0o777 == 0o644


def test_track_bag_out_has_the_node_covariance_layout(tmp_path: Path) -> None:
    from imu_planar_odom.ros.conversions import new_odometry
    from mcap_decode import read_ros2_messages
    out = tmp_path / 'odom_bag'
    assert track_main([str(ROOT / DEMO_BAG), '-o', str(tmp_path / 't.csv'), '--bag-out',
                       str(out), '--quiet']) == 0
    odom = [m.ros_msg for m in read_ros2_messages(next(out.glob('*.mcap')), ['/odom'])]
    node_msg = new_odometry('odom', 'base_link')
    last = odom[-1]
    pose, twist = np.array(last.pose.covariance)[::7], np.array(last.twist.covariance)[::7]
    assert pose[0] == pose[1] > 0 and pose[5] > 0 and twist[0] > 0 and twist[5] > 0
    # The unobserved slots are those the node publishes as unobserved.
    for got, node in ((pose, node_msg.pose.covariance), (twist, node_msg.twist.covariance)):
        constant = np.array(node)[::7] > 0
        assert np.array_equal(got[constant], np.array(node)[::7][constant])


def test_track_never_overwrites_its_input(tmp_path: Path,
                                          capsys: pytest.CaptureFixture) -> None:
    import shutil
    bag = tmp_path / 'bag'
    shutil.copytree(ROOT / DEMO_BAG, bag)
    before = sorted(p.name for p in bag.iterdir())
    assert track_main([str(bag), '-o', str(tmp_path / 't.csv'), '--bag-out', str(bag),
                       '--force']) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: ') and 'is or contains the input' in err
    assert sorted(p.name for p in bag.iterdir()) == before
    assert not (tmp_path / 't.csv').exists()
