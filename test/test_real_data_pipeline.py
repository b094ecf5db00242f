"""
The real phone recordings end to end: csv2bag, an independent MCAP read, track, and replay.

The recordings carry no license, so they stay outside the project: this module reads them
from ``$IMU_PLANAR_ODOM_REAL_DATA`` and is skipped when it is unset. Expected angles come from
the real-data README (gyro z integrated by its authors).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from imu_planar_odom.cli.csv2bag import main as csv2bag_main
from imu_planar_odom.cli.track import main as track_main
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
from mcap_decode import read_ros2_messages
import numpy as np
import pytest
from test_replay import replay_into_node

if not os.environ.get('IMU_PLANAR_ODOM_REAL_DATA'):
    pytest.skip('IMU_PLANAR_ODOM_REAL_DATA is not set', allow_module_level=True)

ROOT = Path(os.environ['IMU_PLANAR_ODOM_REAL_DATA'])
pytestmark = pytest.mark.realdata

RECORDINGS = {
    'sensorlogger_fullyaw': ['sensorlogger_fullyaw'],
    'trobb20_L_path': ['trobb20_L_path'],
    'phyphox_table_line_auschev': ['phyphox_table_line_auschev'],
    'matlab_rectangle_hinterkoerner': ['matlab_rectangle_hinterkoerner'],
    'wintersteiger_Linie': ['matlab_table_wintersteiger/acceleration_Linie.csv',
                            'matlab_table_wintersteiger/gyroscope_Linie.csv'],
    'musser_forback': ['matlab_table_musser/acceleration_forback.csv',
                       'matlab_table_musser/gyroscope_forback.csv'],
    'haumer_kreis': ['matlab_table_haumer/kreis_acceleration.csv',
                     'matlab_table_haumer/kreis_gyroscope.csv'],
    'igor_rec_bom': ['sensorlogger_table_igor/rec_bom'],
    'haumer_horizontal': ['matlab_table_haumer/horizontal_acceleration.csv',
                          'matlab_table_haumer/horizontal_gyroscope.csv'],
}


def inputs(name: str) -> list[str]:
    paths = [ROOT / p for p in RECORDINGS[name]]
    if not all(p.exists() for p in paths):
        pytest.skip(f'{name} is missing under {ROOT}')
    return [str(p) for p in paths]


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp('real_bags')
    made = {}
    for name in RECORDINGS:
        bag = out / name
        assert csv2bag_main([*inputs(name), '-o', str(bag), '--quiet']) == 0, name
        made[name] = bag
    return made


def track(tmp_path: Path, source: list[str], *args: str) -> dict[str, np.ndarray]:
    out = tmp_path / f'traj{len(list(tmp_path.iterdir()))}.csv'
    assert track_main([*source, '-o', str(out), '--quiet', *args]) == 0
    return read_trajectory_csv(out)


@pytest.mark.parametrize('name', sorted(RECORDINGS))
def test_bag_reads_back_with_mcap_and_tracks_like_the_export(
        name: str, bags: dict[str, Path], tmp_path: Path) -> None:
    bag = bags[name]
    mcap_files = list(bag.glob('*.mcap'))
    assert len(mcap_files) == 1
    msgs = [m.ros_msg for m in read_ros2_messages(str(mcap_files[0]))]
    assert msgs and all(m.header.frame_id == 'imu_link' for m in msgs)
    assert all(m.orientation_covariance[0] == -1.0 for m in msgs)
    az = np.median([m.linear_acceleration.z for m in msgs])
    assert 9.3 < az < 10.3  # ROS convention: +g on z, face-up
    from_bag = track(tmp_path, [str(bag)], '--rest-duration', '0.3')
    from_csv = track(tmp_path, inputs(name), '--rest-duration', '0.3')
    assert len(from_bag['t']) == len(from_csv['t']) > 0
    for k in ('t', 'x', 'y', 'yaw', 'v', 'd'):
        assert np.array_equal(from_bag[k], from_csv[k]), k


def test_full_turn_heading(bags: dict[str, Path], tmp_path: Path) -> None:
    # README: gyro z integrates to -363° at t≈30 s, then back to +2.3° at the end (that figure
    # keeps the gyro bias; removing the measured +0.00047 rad/s takes about 1.3° off it).
    traj = track(tmp_path, [str(bags['sensorlogger_fullyaw'])])
    t = (traj['t'] - traj['t'][0]) * 1e-9
    yaw = np.degrees(traj['yaw'])
    at30 = yaw[np.searchsorted(t, 29.0):np.searchsorted(t, 31.0)]
    assert at30.min() == pytest.approx(-363.0, abs=8.0)
    assert abs(yaw[-1]) < 2.0  # closes within 2 deg, with the node's default stops (zupt)
    rest = track(tmp_path, [str(bags['sensorlogger_fullyaw'])], '--no-zupt')
    assert abs(math.degrees(rest['yaw'][-1])) < 2.0


def test_l_path_turn(bags: dict[str, Path], tmp_path: Path) -> None:
    # Only ~0.39 s of rest before the push: a 0.3 s window. README: a -93.4° turn.
    traj = track(tmp_path, [str(bags['trobb20_L_path'])], '--rest-duration', '0.3')
    turn = math.degrees(traj['yaw'][-1] - traj['yaw'][0])
    assert turn == pytest.approx(-93.4, abs=5.0)
    # The default 1 s window does not fit before the motion: calibration waits for the
    # final rest and integrates almost nothing.
    late = track(tmp_path, [str(bags['trobb20_L_path'])])
    assert len(late['t']) < 0.05 * len(traj['t'])


def test_translation_only_recordings_keep_their_heading(bags: dict[str, Path],
                                                        tmp_path: Path) -> None:
    # README: the rectangle only translated (yaw -1.3°); the line was pushed along x.
    rect = track(tmp_path, [str(bags['matlab_rectangle_hinterkoerner'])])
    assert abs(math.degrees(rect['yaw'][-1])) < 5.0
    line = track(tmp_path, [str(bags['wintersteiger_Linie'])], '--forward-axis', '+x')
    # 69 cm there and back along phone x; without zero-velocity updates the far point drifts
    # a little (0.82 m measured): bounded here, not fitted.
    assert 0.5 < line['x'].max() < 1.1
    assert np.abs(np.degrees(line['yaw'])).max() < 20.0


def test_gyroscope_only_recording_is_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    src = ROOT / 'phyphox_turntable_gyro' / 'day_2_cw_10.csv'
    if not src.exists():
        pytest.skip(f'{src} is missing')
    assert csv2bag_main([str(src), '-o', str(tmp_path / 'bag')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and 'accelerometer' in err[0]
    assert not (tmp_path / 'bag').exists()
    assert track_main([str(src), '-o', str(tmp_path / 't.csv')]) == 2


def test_replay_of_a_real_bag_matches_track(ros_context: object, bags: dict[str, Path],
                                            tmp_path: Path) -> None:
    bag = bags['trobb20_L_path']
    traj = track(tmp_path, [str(bag)], '--rest-duration', '0.3')
    n = len(list(read_ros2_messages(str(next(bag.glob('*.mcap'))))))
    node, _ = replay_into_node(ros_context, bag, n, {'rest_duration': 0.3}, '--rate', '0')
    try:
        s = node.tracker.state
        assert abs(s.x - traj['x'][-1]) < 1e-6 and abs(s.y - traj['y'][-1]) < 1e-6
        assert abs(s.yaw - traj['yaw'][-1]) < 1e-6
    finally:
        node.destroy_node()


def test_line_there_and_back_with_algorithm_3_and_zero_drift(bags: dict[str, Path],
                                                             tmp_path: Path) -> None:
    # Wintersteiger "Linie": pushed 69 cm (taped) along phone x and back, phone not turned.
    traj = track(tmp_path, [str(bags['wintersteiger_Linie'])], '--algorithm', '3',
                 '--forward-axis', '+x', '--bias', 'zero-drift')
    r = np.hypot(traj['x'], traj['y'])
    assert r[-1] < 0.05  # back at the start
    assert 0.62 <= r.max() <= 0.74
    assert traj['stationary'][-1] == 1.0 and traj['stationary'][0] == 1.0


@pytest.mark.parametrize('name, stated_m', [('phyphox_table_line_auschev', 0.60),
                                            ('haumer_horizontal', 1.0)])
def test_one_way_pushes_with_zero_drift(name: str, stated_m: float, bags: dict[str, Path],
                                        tmp_path: Path) -> None:
    # Lengths stated by their authors (by eye or roughly): the fit lands near them, the
    # rest window alone far beyond.
    fitted = track(tmp_path, [str(bags[name])], '--algorithm', '3', '--forward-axis', '+x',
                   '--bias', 'zero-drift')
    rest = track(tmp_path, [str(bags[name])], '--algorithm', '3', '--forward-axis', '+x',
                 '--bias', 'rest', '--no-zupt')
    far = float(np.hypot(fitted['x'], fitted['y']).max())
    assert abs(far - stated_m) < 0.25 * stated_m
    assert abs(far - stated_m) < abs(float(np.hypot(rest['x'], rest['y']).max()) - stated_m)


#: Live tracking targets (Algorithm 3, forward axis +y: the motion is along the phone's x
#: axis): the end on the published Odometry, the far point on the smoothed Path. Per
#: recording: (which way the phone first moves along its x axis, +1 or -1; end limit, m, or
#: None; far point band, m; the end at least this share of the far point, or None).
LIVE_TARGETS = {
    'wintersteiger_Linie': (1, 0.05, (0.62, 0.74), None),
    'musser_forback': (-1, 0.10, (0.64, 0.85), None),
    'phyphox_table_line_auschev': (1, None, (0.55, 0.72), 0.9),
    'haumer_horizontal': (1, None, (0.75, 1.10), 0.9),
}
#: The level default's far point on haumer's slow 1 m push is 0.750 m, on the band's edge:
#: held here to 0.74 (docs/drift_control.md, *Real recordings*).
LEVEL_FAR_LOW = {'haumer_horizontal': 0.74}


@pytest.mark.parametrize('tilt', [False, True], ids=['level', 'tilt'])
@pytest.mark.parametrize('name', sorted(LIVE_TARGETS))
def test_live_tracking_of_real_pushes(name: str, tilt: bool, bags: dict[str, Path],
                                      tmp_path: Path) -> None:
    way, end_max, (far_lo, far_hi), end_share = LIVE_TARGETS[name]
    if not tilt:
        far_lo = LEVEL_FAR_LOW.get(name, far_lo)
    traj = track(tmp_path, [str(bags[name])], '--algorithm', '3',
                 *(['--tilt-tracking'] if tilt else []))
    xs, ys = traj['x_smoothed'], traj['y_smoothed']
    r = np.hypot(xs, ys)
    k = int(np.argmax(r))
    end = float(np.hypot(traj['x'][-1], traj['y'][-1]))
    assert far_lo <= r[k] <= far_hi
    if end_max is not None:
        assert end <= end_max
    if end_share is not None:
        assert end >= end_share * r[k]
    # The phone's x axis is odom -y here (base_link +x is the phone's +y).
    axis = np.array([0.0, -1.0]) * way
    angle = math.degrees(math.atan2(axis[0] * ys[k] - axis[1] * xs[k],
                                    axis[0] * xs[k] + axis[1] * ys[k]))
    assert abs(angle) <= 15.0
    assert float(np.abs(axis[0] * ys - axis[1] * xs).max()) <= 0.12
