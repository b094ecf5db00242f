"""
Beyond the paper: Algorithm 3, zero-velocity updates (ZUPT) and zero-drift offsets.

Drift-control targets on the simulator with fixed seeds: each bias mode is
run exactly as ``track`` runs it (rest = ``--bias rest --no-zupt``, zupt = ``--zupt``,
zero-drift = ``--bias zero-drift``).
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays, track_zero_drift
from imu_planar_odom.core.scoring import Reference, score_track
from imu_planar_odom.core.tracker import PlanarTracker, Status
from imu_planar_odom.sim.motion import Motion, straight
from imu_planar_odom.sim.phone import read_motion, Sampling
from imu_planar_odom.sim.scenarios import merge_streams, SCENARIOS, simulate_scenario
import numpy as np
import pytest

SEED = 2026
ROOT = Path(__file__).resolve().parents[1]
REST = TrackerConfig(zupt=False)
ZUPT = TrackerConfig(zupt=True)


def scored(run: object, traj: object) -> object:
    """Return the score of a trajectory against the run's truth."""
    t = run.truth
    return score_track(Reference(t.stamp_ns, t.x, t.y, t.yaw, t.d), traj.stamp_ns, traj.x,
                       traj.y, traj.yaw, traj.d)


def modes(run: object, algorithm: int = 1) -> dict[str, object]:
    """Return the trajectory of each bias mode."""
    rec = run.recording
    args = (rec.stamp_ns, rec.accel, rec.gyro)
    return {'rest': track_arrays(*args, replace(REST, algorithm=algorithm)).trajectory,
            'zupt': track_arrays(*args, replace(ZUPT, algorithm=algorithm)).trajectory,
            'zero-drift': track_zero_drift(*args, replace(REST, algorithm=algorithm))
            .result.trajectory}


def test_algorithm_3_tracks_a_phone_slid_sideways() -> None:
    # The phone moves along its own x axis (to its right) without turning: base_link -y.
    run = simulate_scenario('straight', Sampling(forward_axis='+x', seed=SEED))
    rec = run.recording
    tr3 = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                       TrackerConfig(algorithm=3, zupt=False)).trajectory
    tr1 = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                       TrackerConfig(algorithm=1, zupt=False)).trajectory
    assert tr3.x[-1] == pytest.approx(0.0, abs=0.05) and tr3.y[-1] == pytest.approx(-2.0, abs=0.05)
    assert np.hypot(tr1.x[-1], tr1.y[-1]) < 0.2  # Algorithm 1 cannot see it
    cruise = np.abs(tr3.v_left + 0.5) < 0.02  # reported as body velocity, leftward negative
    assert cruise.sum() > 200 and np.abs(tr3.v[cruise]).max() < 0.05


def test_stop_and_go_zupt_and_zero_drift_end_within_2_cm() -> None:
    run = simulate_scenario('stopgo', Sampling(seed=SEED))
    tracks = modes(run)
    for mode in ('zupt', 'zero-drift'):
        tr = tracks[mode]
        assert math.hypot(tr.x[-1] - 5.0, tr.y[-1]) < 0.02, mode
    rest = tracks['rest']
    assert math.hypot(rest.x[-1] - 5.0, rest.y[-1]) > 0.1  # what the stops are worth
    assert int(tracks['zupt'].stationary.sum()) > 5 * 100  # the five stops held the pose


@pytest.mark.parametrize('seed', range(SEED, SEED + 6))
def test_zero_drift_on_the_tilted_lego_track(seed: int) -> None:
    # +2 mg once moving: the rest window cannot see it; the fitted offset can.
    run = simulate_scenario('lego-inner', Sampling(tilt_shift_g=0.002, seed=seed))
    tracks = modes(run)
    rest, fitted = scored(run, tracks['rest']), scored(run, tracks['zero-drift'])
    assert fitted.rmse_m <= 0.25 * rest.rmse_m
    assert fitted.rmse_m < 0.04


@pytest.mark.parametrize('name', ['wheel', 'lego-inner', 'figure8', 'loop', 'stopgo'])
def test_zupt_never_worse_and_never_stops_a_moving_phone(name: str) -> None:
    run = simulate_scenario(name, Sampling(seed=SEED))
    tracks = modes(run)
    rest, zupt = scored(run, tracks['rest']), scored(run, tracks['zupt'])
    assert zupt.rmse_m <= rest.rmse_m + max(0.05 * rest.rmse_m, 0.005)
    tr = tracks['zupt']
    true_speed = np.abs(run.truth.v[np.searchsorted(run.truth.stamp_ns, tr.stamp_ns)])
    assert not np.any(tr.stationary & (true_speed > 0.01))
    assert tr.stationary[-1]  # the rest at the end is found


def test_zero_drift_reports_the_papers_offset_gap() -> None:
    # The paper: the zero-drift offset was 6.2e-3 g, more than 30 % from the rest mean.
    run = simulate_scenario('lego-inner', Sampling(tilt_shift_g=0.002, seed=SEED))
    rec = run.recording
    zd = track_zero_drift(rec.stamp_ns, rec.accel, rec.gyro, REST)
    fitted = zd.fit.segments[0].a_fwd / 9.80665
    rest = zd.fit.rest.a_fwd / 9.80665
    assert fitted == pytest.approx(6.2e-3, abs=0.3e-3)
    assert abs(fitted - rest) / fitted > 0.3
    lines = zd.fit.describe()
    assert 'rest off by -3' in lines[1]  # printed beside each other, in %


def still(seconds: float) -> Motion:
    """Return a motion that does not move for ``seconds`` s."""
    return Motion('still', seconds, np.zeros_like, np.zeros_like, np.zeros_like)


def test_a_recording_that_never_stops_falls_back_with_one_warning() -> None:
    run = simulate_scenario('loop', Sampling(rest_after_s=0.0, seed=SEED))
    rec = run.recording
    zd = track_zero_drift(rec.stamp_ns, rec.accel, rec.gyro, REST)
    assert zd.fit is None and zd.warning.startswith('zero-drift: no still interval after')
    plain = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, REST).trajectory
    assert np.array_equal(zd.result.trajectory.x, plain.x)


def test_a_stop_shorter_than_the_window_is_not_a_stop() -> None:
    motion = SCENARIOS['stopgo'].motion
    short = replace(ZUPT, zupt_window=2.0)  # longer than the 1.5 s stops
    run = simulate_scenario('stopgo', Sampling(seed=SEED))
    rec = run.recording
    result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, short)
    tr = result.trajectory
    assert result.counters.stops == 1  # only the rest at the end
    true_speed = np.abs(run.truth.v[np.searchsorted(run.truth.stamp_ns, tr.stamp_ns)])
    assert not np.any(tr.stationary & (true_speed > 0.01))
    t = (tr.stamp_ns - Sampling().motion_start_ns) * 1e-9
    during = t < motion().duration
    assert np.all(np.abs(np.diff(tr.x[during])) < 0.01)  # no jump of the pose


def _stationary_run(accel_edit: object) -> tuple[list, np.ndarray]:
    """Track a phone that rests, slides 1 m, and rests 4 s with ``accel_edit`` applied."""
    motion = straight(v_max=0.5, t_ramp=1.0, t_cruise=1.0)
    sampling = Sampling(rest_s=2.0, rest_after_s=4.0, seed=SEED)
    rec = merge_streams(read_motion(motion, SCENARIOS['straight'].model, sampling), 'edit')
    t = (rec.stamp_ns - sampling.motion_start_ns) * 1e-9
    accel = rec.accel.copy()
    accel_edit(accel, t > motion.duration + 1.0)
    tracker = PlanarTracker(ZUPT)
    updates = [tracker.step(s, *a, *g) for s, a, g in zip(rec.stamp_ns.tolist(),
                                                          accel.tolist(), rec.gyro.tolist())]
    xs = np.array([u.state.x for u in updates if u.state is not None])
    return updates, xs


def test_nans_inside_a_stop_are_dropped_and_the_stop_holds() -> None:
    def nans(a: np.ndarray, late: np.ndarray) -> None:
        a[np.flatnonzero(late)[::7], 0] = np.nan
    updates, xs = _stationary_run(nans)
    assert sum(u.status is Status.NON_FINITE for u in updates) > 10
    held = [u for u in updates if u.status is Status.STATIONARY]
    assert len(held) > 300
    # The rest after calibration, ended by the push, then one stop that the NaNs do not break.
    assert [u.stop for u in updates if u.stop] == ['begin', 'end', 'begin']
    assert np.all(np.abs(np.diff(xs)) < 0.02)


def test_a_face_down_stop_keeps_the_biases() -> None:
    def flipped(a: np.ndarray, late: np.ndarray) -> None:
        a[late, 2] *= -1.0
        a[-40:, 1] += 1.0  # and moved again at the very end, which ends the stop
    updates, xs = _stationary_run(flipped)
    ends = [u.message for u in updates if u.stop == 'end']
    assert any('face-down' in m and 'biases kept' in m for m in ends), ends
    assert np.all(np.abs(np.diff(xs)) < 0.02)


def test_a_phone_resting_tilted_is_not_taken_for_a_stop() -> None:
    # 8 deg of tilt leaks 1.4 m/s² of gravity into a_x: its mean is far from the bias, so the
    # window is not still; the biases stay as they were and the pose does not jump.
    def tilted(a: np.ndarray, late: np.ndarray) -> None:
        a[late, 0] += 9.80665 * math.sin(math.radians(8.0))
    updates, xs = _stationary_run(tilted)
    begins = [u for u in updates if u.stop == 'begin']
    late_start = updates[-1].stamp_ns - 3_000_000_000
    assert not [u for u in begins if u.stamp_ns > late_start]
    assert np.all(np.abs(np.diff(xs)) < 0.02)


def test_track_modes_stationary_column_and_bias_file(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    from imu_planar_odom.cli.track import main as track_main
    from imu_planar_odom.io.bias_file import read_bias_file
    from imu_planar_odom.io.trajectory_csv import read_trajectory_csv, TRACK_HEADER
    bag = ROOT / 'bags' / 'stopgo'
    out, biases = tmp_path / 't.csv', tmp_path / 'b.yaml'
    assert track_main([str(bag), '-o', str(out), '--bias-file', str(biases)]) == 0
    text = capsys.readouterr().out
    assert 'algorithm 1, biases zupt:' in text and text.count('stop: ') >= 10
    assert out.read_text().splitlines()[0] == TRACK_HEADER
    traj = read_trajectory_csv(out)
    assert set(np.unique(traj['stationary'])) == {0.0, 1.0}
    saved = read_bias_file(biases, '+y')
    assert saved.a_fwd == pytest.approx(0.0588, abs=0.002)  # the stopgo phone's a_y bias
    # Started from that file: no rest window, the first sample starts the track.
    assert track_main([str(bag), '-o', str(tmp_path / 'u.csv'), '--bias-file', str(biases),
                       '--use-bias-file', '--quiet']) == 0
    started = read_trajectory_csv(tmp_path / 'u.csv')
    assert started['t'][0] < traj['t'][0] - 900_000_000
    assert track_main([str(bag), '-o', str(tmp_path / 'z.csv'), '--bias', 'zero-drift']) == 0
    text = capsys.readouterr().out
    assert 'zero-drift: 5 moving segments between stops' in text
    assert 'biases zero-drift' in text and 'rest off by' in text
    # The wrong axis in a bias file is refused with one line.
    assert track_main([str(bag), '-o', str(tmp_path / 'w.csv'), '--bias-file', str(biases),
                       '--use-bias-file', '--forward-axis', '+x']) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'error: {biases}: written for forward_axis') and err.count('\n') == 1
    assert not (tmp_path / 'w.csv').exists()


def test_bias_file_errors(tmp_path: Path) -> None:
    from imu_planar_odom.io.bias_file import read_bias_file
    from imu_planar_odom.io.errors import InputError
    path = tmp_path / 'b.yaml'
    for text, message in (("forward_axis: '+y'\na_fwd: nope\n", 'a_fwd: expected a finite'),
                          ('- 1\n- 2\n', 'expected a mapping'),
                          ("forward_axis: '+y'\na_fwd: [1\n", 'not YAML')):
        path.write_text(text)
        with pytest.raises(InputError, match=message):
            read_bias_file(path, '+y')
    with pytest.raises(InputError, match='cannot read'):
        read_bias_file(tmp_path / 'missing.yaml', '+y')


def test_zero_drift_ignores_handling_before_the_rest_and_refuses_gaps() -> None:
    run = simulate_scenario('stopgo', Sampling(rest_s=3.0, seed=SEED))
    rec = run.recording
    gyro = rec.gyro.copy()
    t = (rec.stamp_ns - Sampling(rest_s=3.0).motion_start_ns) * 1e-9
    gyro[t < -2.2, 2] += 0.3  # turned in the hand before it was set down
    zd = track_zero_drift(rec.stamp_ns, rec.accel, gyro, REST)
    assert zd.fit is not None and abs(zd.fit.w_z - 0.005) < 5e-4
    tr = zd.result.trajectory
    assert math.hypot(tr.x[-1] - 5.0, tr.y[-1]) < 0.02
    # A gap over max_dt during a push: the velocity across it is unknown.
    keep = ~((t > 4.0) & (t < 4.6))
    zd = track_zero_drift(rec.stamp_ns[keep], rec.accel[keep], rec.gyro[keep], REST)
    assert zd.fit is None and 'gaps longer than max_dt' in zd.warning


def test_zero_drift_on_a_recording_that_only_rests_holds_the_pose() -> None:
    model = SCENARIOS['straight'].model
    rec = merge_streams(read_motion(still(5.0), model, Sampling(seed=SEED)), 'still')
    zd = track_zero_drift(rec.stamp_ns, rec.accel, rec.gyro, REST)
    assert zd.fit is not None and not zd.fit.segments
    assert 'no motion after the rest window' in zd.fit.describe()[0]
    tr = zd.result.trajectory
    assert np.all(tr.x == 0.0) and np.all(tr.y == 0.0) and tr.stationary.all()


def test_motion_right_after_a_gap_in_a_stop_is_integrated_and_counted() -> None:
    run = simulate_scenario('stopgo', Sampling(seed=SEED))
    rec = run.recording
    t = (rec.stamp_ns - Sampling().motion_start_ns) * 1e-9
    # A 0.7 s hole in the second stop that ends just as the next push starts.
    push2 = 4.0 + 1.5
    keep = ~((t > push2 - 0.9) & (t < push2 + 0.02))
    tracker = PlanarTracker(ZUPT)
    updates = [tracker.step(s, *a, *g) for s, a, g in zip(rec.stamp_ns[keep].tolist(),
                                                          rec.accel[keep].tolist(),
                                                          rec.gyro[keep].tolist())]
    c = tracker.counters
    poses = sum(u.state is not None for u in updates)
    assert poses == c.integrated + c.calibrations + c.stationary
    ends = [u for u in updates if u.stop == 'end']
    assert all(u.status is Status.INTEGRATED for u in ends[1:])
    assert c.received == (poses + c.gaps + c.non_finite + c.not_after
                          + sum(u.status is Status.CALIBRATING for u in updates))


def test_a_bias_file_ages(tmp_path: Path) -> None:
    from imu_planar_odom.core.stationary import aged
    from imu_planar_odom.io.bias_file import read_bias_file, write_bias_file
    run = simulate_scenario('straight', Sampling(seed=SEED))
    rec = run.recording
    bias = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, REST).biases[0]
    path = tmp_path / 'b.yaml'
    write_bias_file(path, bias, '+y', bias.end_ns)
    back = read_bias_file(path, '+y')
    assert back.a_fwd == bias.a_fwd and back.w_z_se == bias.w_z_se
    week = aged(back, back.end_ns + 7 * 86400 * 10**9)
    assert week.a_fwd == back.a_fwd and week.a_fwd_se > 10 * back.a_fwd_se
    assert aged(back, back.end_ns).a_fwd_se == pytest.approx(back.a_fwd_se)
    path.write_text(path.read_text().replace(f'stamp: {bias.end_ns * 1e-9:.9f}', 'stamp: .inf'))
    from imu_planar_odom.io.errors import InputError
    with pytest.raises(InputError, match='stamp'):
        read_bias_file(path, '+y')


def test_track_bias_file_never_replaces_an_input_or_output(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from imu_planar_odom.cli.track import main as track_main
    import shutil
    bag = tmp_path / 'bag'
    shutil.copytree(ROOT / 'bags' / 'stopgo', bag)
    before = sorted((p.name, p.stat().st_size) for p in bag.iterdir())
    out = tmp_path / 't.csv'
    for target in (out, bag / 'metadata.yaml'):
        assert track_main([str(bag), '-o', str(out), '--bias-file', str(target)]) == 2
        assert capsys.readouterr().err.startswith(f'error: {target}')
    assert not out.exists()
    assert sorted((p.name, p.stat().st_size) for p in bag.iterdir()) == before


def test_a_rest_off_the_biases_is_reported_once() -> None:
    # The phone comes to rest tilted by 3 deg: still, but 0.5 m/s² off; not a stop, said once.
    def tilted(a: np.ndarray, late: np.ndarray) -> None:
        a[late, 1] += 9.80665 * math.sin(math.radians(3.0))
    updates, _ = _stationary_run(tilted)
    said = [u.message for u in updates if 'reads still' in u.message]
    assert len(said) == 1 and 'not taken for a stop' in said[0]
    assert '+0.51' in said[0]
