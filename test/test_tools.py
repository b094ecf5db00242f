"""``simulate --truth``, ``track --truth`` and ``--plot``, and ``demo`` end to end."""

from __future__ import annotations

from pathlib import Path

from imu_planar_odom.cli.demo import main as demo_main
from imu_planar_odom.cli.simulate import main as simulate_main
from imu_planar_odom.cli.track import main as track_main
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DEMO_BAG = Path('bags/demo_loop')


def test_simulate_truth_scores_track(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag, truth_csv, traj_csv = tmp_path / 'wheel', tmp_path / 'truth.csv', tmp_path / 't.csv'
    assert simulate_main(['wheel', '-o', str(bag), '--truth', str(truth_csv)]) == 0
    assert simulate_main(['wheel', '-o', str(bag)]) == 2  # exists, no --force
    capsys.readouterr()
    assert track_main([str(bag), '-o', str(traj_csv), '--truth', str(truth_csv)]) == 0
    out = capsys.readouterr().out
    truth, traj = read_trajectory_csv(truth_csv), read_trajectory_csv(traj_csv)
    idx = np.searchsorted(truth['t'], traj['t'])
    assert np.array_equal(truth['t'][idx], traj['t'])  # paired by stamp, exactly
    err = np.hypot(traj['x'] - truth['x'][idx], traj['y'] - truth['y'][idx])
    assert err.max() < 0.1  # ten turns of the 22 cm wheel, biases removed at rest
    assert traj['d'][-1] == pytest.approx(truth['d'][-1], rel=0.02)
    rmse = float(np.sqrt(np.mean(err * err)))
    assert f'position RMSE       {rmse:.3f} m' in out
    assert f'end-point error     {err[-1]:.3f} m' in out
    assert f'{traj["d"][-1] - truth["d"][-1]:+.3f} m' in out and 'final heading error' in out


def test_track_truth_that_does_not_meet_the_track(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    truth = tmp_path / 'truth.csv'
    truth.write_text('t,x,y,yaw,v,d\n1.0,0,0,0,0,0\n2.0,1,0,0,1,1\n')
    out = tmp_path / 't.csv'
    assert track_main([str(ROOT / DEMO_BAG), '-o', str(out), '--truth', str(truth)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'error: {truth}: no pose of the track lies inside')
    assert err.count('\n') == 1
    assert not out.exists()
    truth.write_text('t,x,y,yaw,v,d\n1.0,0,0,0,0,0\n0.5,1,0,0,1,1\n')
    assert track_main([str(ROOT / DEMO_BAG), '-o', str(out), '--truth', str(truth)]) == 2
    assert f'{truth}:3: t = 0.5 s is not after' in capsys.readouterr().err


def test_track_plot_draws_figures_5_to_7(tmp_path: Path) -> None:
    truth = ROOT / 'bags' / 'demo_loop_truth.csv'
    assert track_main([str(ROOT / DEMO_BAG), '-o', str(tmp_path / 't.csv'), '--truth',
                       str(truth), '--plot', str(tmp_path / 'plots'), '--quiet']) == 0
    names = sorted(p.name for p in (tmp_path / 'plots').iterdir())
    assert names == ['fig5_speed.png', 'fig6_heading.png', 'fig7_path_length.png',
                     'trajectory.png']


@pytest.mark.slow
def test_demo_runs_the_node_scores_and_draws(tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    assert demo_main(['--bags', str(ROOT / 'bags'), '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count('equals offline Algorithm 1 to 0.0e+00 m') == 5
    table = (tmp_path / 'accuracy.md').read_text()
    assert table in out
    for row in ('| LEGO inner track (7.08 m) | 1: accel + gyro |',
                '| LEGO inner track (7.08 m) | 2: accel only |',
                '| bicycle wheel, r = 22 cm, ten turns | 1: accel + gyro |',
                '| rounded square, 1 m sides (6.40 m) | 2: accel only |',
                '| wheel: radius of the circles traced by Algorithm 1 | about 22 cm |',
                '6.2·10⁻³ g, more than 30 % from the rest mean'):
        assert row in table
    for name in ('fig4_bias_speed', 'fig5_speed', 'fig6_heading', 'fig7_path_length',
                 'fig8_lego_trajectories', 'fig9_wheel'):
        assert (tmp_path / f'{name}.png').stat().st_size > 10_000


def test_demo_without_carried_bags_simulates_them(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    # An explicit --bags folder must hold the bags: one error line, nothing written.
    assert demo_main(['--bags', str(tmp_path / 'none'), '--out', str(tmp_path / 'x'),
                      '--no-node']) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'error: {tmp_path / "none"}') and err.count('\n') == 1
    assert not (tmp_path / 'x').exists()
    # Where there is no bags/ at all (an installed package), it simulates them in memory.
    monkeypatch.chdir(tmp_path)
    assert demo_main(['--out', str(tmp_path / 'o'), '--no-plot', '--no-node']) == 0
    assert 'simulated in memory' in capsys.readouterr().out
    simulated = (tmp_path / 'o' / 'accuracy.md').read_text()
    assert demo_main(['--bags', str(ROOT / 'bags'), '--out', str(tmp_path / 'c'),
                      '--no-plot', '--no-node']) == 0
    carried = (tmp_path / 'c' / 'accuracy.md').read_text()
    # The carried bags are the simulator's output: the same numbers either way.
    table = [line for line in carried.splitlines() if line.startswith('| ')]
    assert table == [line for line in simulated.splitlines() if line.startswith('| ')]
    # And the README shows that table as it is.
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert len(table) > 15 and [r for r in table if r not in readme] == []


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
    assert 'algorithm 1, biases zupt:' in out.stdout and (tmp_path / 't.csv').exists()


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
    moving = odom[len(odom) // 2]  # half way round the loop
    full = np.array(moving.pose.covariance).reshape(6, 6)
    assert np.array_equal(full, full.T) and full[0, 1] != 0.0  # x and y correlated
    pose, twist = full.diagonal(), np.array(moving.twist.covariance)[::7]
    assert pose[0] > 0 and pose[1] > 0 and pose[5] > 0 and twist[0] > 0 and twist[5] > 0
    # Held by a zero-velocity update at the end: the speed is known to be zero, and the pose
    # covariance, conditioned on that where the stop corrected the pose, stays positive.
    assert odom[-1].twist.covariance[0] == 0.0 and odom[-1].pose.covariance[0] > 0.0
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
