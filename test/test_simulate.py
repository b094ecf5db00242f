"""The simulator: the paper's motions, the iPhone 4 error model, and its export formats."""

from __future__ import annotations

import math
from pathlib import Path

from imu_planar_odom.cli.csv2bag import main as csv2bag_main
from imu_planar_odom.cli.simulate import main as simulate_main
from imu_planar_odom.io.bag_reader import read_imu_bag
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
from imu_planar_odom.sim.motion import (figure8, G, lego_inner, lego_inner_layout, Motion,
                                        stop_and_go, truth_at, wheel)
from imu_planar_odom.sim.phone import MG, PhoneModel, read_motion, Sampling
from imu_planar_odom.sim.scenarios import SCENARIOS, simulate_scenario
import numpy as np
import pytest


def sampled(motion: Motion, step_s: float = 1e-3) -> object:
    """Return the truth of ``motion`` every ``step_s`` s from its start to 0.5 s after."""
    stamps = np.arange(0, int((motion.duration + 0.5) * 1e9), int(step_s * 1e9))
    return truth_at(motion, stamps, 0)


@pytest.mark.parametrize('motion, length', [(lego_inner(), 7.08), (figure8(), 2 * math.pi),
                                            (wheel(), 11 * 2 * math.pi * 0.22)])
def test_closed_motions_return_to_the_start(motion: Motion, length: float) -> None:
    t = sampled(motion)
    assert t.d[-1] == pytest.approx(length, abs=0.01)
    assert math.hypot(t.x[-1], t.y[-1]) < 1e-3
    turns = round(t.yaw[-1] / (2 * math.pi))
    assert t.yaw[-1] == pytest.approx(2 * math.pi * turns, abs=1e-3)
    assert t.v[0] == 0.0 and t.v[-1] == pytest.approx(0.0, abs=1e-9)


def test_lego_track_turns_both_ways_around_a_waist() -> None:
    layout = lego_inner_layout()
    radii = {round(1 / abs(c), 6) for _, c in layout.segments if c}
    assert radii == {0.4}
    assert {np.sign(c) for _, c in layout.segments if c} == {-1.0, 1.0}
    t = sampled(lego_inner())
    assert t.v.max() == pytest.approx(0.3, abs=1e-6)
    # The waist: the track is narrower half way up than below and above it.
    y_mid = 0.5 * (t.y.min() + t.y.max())
    width = [np.ptp(t.x[np.abs(t.y - y) < 0.02]) for y in (y_mid - 0.7, y_mid, y_mid + 0.7)]
    assert width[1] < width[0] - 0.2 and width[1] < width[2] - 0.2


def test_figure8_is_two_opposite_loops() -> None:
    m = figure8()
    t = sampled(m)
    assert t.v.max() == pytest.approx(0.35, abs=1e-6)
    assert t.yaw.max() == pytest.approx(2 * math.pi, abs=1e-3)  # left loop, then back
    assert np.ptp(t.y) == pytest.approx(2.0, abs=1e-3)
    assert np.ptp(t.x) == pytest.approx(1.0, abs=1e-3)


def test_stop_and_go_is_five_pushes_and_four_stops() -> None:
    m = stop_and_go()
    t = sampled(m)
    assert t.x[-1] == pytest.approx(5.0, abs=1e-6) and np.abs(t.y).max() < 1e-12
    assert t.v.max() == pytest.approx(0.5, abs=1e-6)
    moving = t.v > 1e-9
    starts = np.flatnonzero(moving[1:] & ~moving[:-1])
    stops = np.flatnonzero(~moving[1:] & moving[:-1])
    assert len(starts) == 5 and len(stops) == 5  # the first push starts at t = 0
    assert np.allclose((t.stamp_ns[starts[1:]] - t.stamp_ns[stops[:4]]) * 1e-9, 1.5, atol=2e-3)
    for k in range(5):  # one metre per push
        assert t.x[stops[k]] == pytest.approx(k + 1.0, abs=1e-3)


def test_wheel_spins_up_over_a_quarter_turn_and_brakes_over_three() -> None:
    m = wheel()
    t = sampled(m)
    at_speed = np.flatnonzero(t.v >= 1.0 - 1e-9)
    assert t.yaw[at_speed[0]] == pytest.approx(math.pi / 2, abs=0.01)
    assert t.yaw[-1] - t.yaw[at_speed[-1]] == pytest.approx(1.5 * math.pi, abs=0.01)


def test_phone_readings_are_digitised_clipped_and_on_two_clocks() -> None:
    model = PhoneModel(accel_bias=(0.0, 0.0, 0.0), gyro_bias=(0.0, 0.0, 0.0))
    s = read_motion(stop_and_go(), model, Sampling(seed=1))
    assert np.allclose(s.accel / model.accel_digit, np.round(s.accel / model.accel_digit))
    assert np.allclose(s.gyro / model.gyro_digit, np.round(s.gyro / model.gyro_digit))
    assert s.gyro_ns[0] - s.accel_ns[0] == 4_400_000  # its own clock, 4.4 ms later
    assert np.all(np.diff(s.accel_ns) == 10_000_000)
    # ±2 g: a violent push saturates the forward axis.
    fast = stop_and_go(v_peak=20.0)
    a = read_motion(fast, model, Sampling(seed=1)).accel
    assert a[:, 1].max() == pytest.approx(2 * G, abs=model.accel_digit)


def test_biases_noise_and_tilt_shift() -> None:
    sc = SCENARIOS['stopgo']
    sampling = Sampling(rest_s=5.0, rest_after_s=5.0, tilt_shift_g=0.002, seed=3)
    s = read_motion(sc.motion(), sc.model, sampling)
    t = (s.accel_ns - sampling.motion_start_ns) * 1e-9
    before, after = s.accel[t < 0], s.accel[t > sc.motion().duration]
    bias = np.asarray(sc.accel_bias_mg) * MG
    se = sc.model.accel_noise / math.sqrt(before.shape[0])
    assert np.allclose(before.mean(axis=0) - [0, 0, G], bias, atol=4 * se)
    assert np.allclose(before.std(axis=0), sc.model.accel_noise, rtol=0.15)
    shift = after.mean(axis=0) - before.mean(axis=0)
    assert shift[1] == pytest.approx(0.002 * G, abs=6 * se)  # forward is +y
    assert abs(shift[0]) < 6 * se
    g_rest = s.gyro[(s.gyro_ns - sampling.motion_start_ns) < 0]
    assert g_rest.mean(axis=0)[2] == pytest.approx(0.005, abs=4e-4)


def test_jitter_and_drops() -> None:
    sc = SCENARIOS['loop']
    base = read_motion(sc.motion(), sc.model, Sampling(seed=9))
    s = read_motion(sc.motion(), sc.model, Sampling(seed=9, jitter=0.2, drop=0.1))
    nominal = base.accel_ns[0] + np.arange(base.accel_ns.shape[0]) * 10_000_000
    k = np.round((s.accel_ns - nominal[0]) / 1e7).astype(int)
    moved = s.accel_ns - nominal[k]
    assert np.abs(moved).max() <= 2_000_000 and np.abs(moved).max() > 1_500_000
    n = base.accel_ns.shape[0]
    kept = s.accel_ns.shape[0] / n
    assert abs(kept - 0.9) < 4 * math.sqrt(0.09 / n)
    assert k[0] == 0 and k[-1] == n - 1  # the first and the last sample stay
    assert np.all(np.diff(s.accel_ns) > 0) and np.all(np.diff(s.gyro_ns) > 0)


def test_same_seed_same_recording_other_seed_other_noise() -> None:
    a, b = simulate_scenario('figure8'), simulate_scenario('figure8')
    c = simulate_scenario('figure8', Sampling(seed=1))
    assert np.array_equal(a.recording.accel, b.recording.accel)
    assert not np.array_equal(a.recording.accel, c.recording.accel)
    assert np.array_equal(a.truth.x, c.truth.x)  # the motion is the same


def test_merged_recording_is_on_the_gyro_stamps_with_truth_there() -> None:
    run = simulate_scenario('lego-inner', Sampling(jitter=0.3, drop=0.05))
    rec, truth = run.recording, run.truth
    assert np.array_equal(truth.stamp_ns, rec.stamp_ns)
    assert np.isin(rec.stamp_ns, run.streams.gyro_ns).all()  # on the gyroscope clock
    # Without drops (and with moderate jitter) the accelerometer spans every gyroscope
    # sample: the merge keeps them all; no jitter moves a sample before the recording's start.
    for seed in range(5):
        run = simulate_scenario('loop', Sampling(jitter=0.2, seed=seed))
        assert np.array_equal(run.recording.stamp_ns, run.streams.gyro_ns)
        assert run.streams.accel_ns[0] > Sampling().start_ns


@pytest.mark.parametrize('fmt', ['phyphox', 'sensorlogger'])
def test_export_formats_go_through_csv2bag_like_the_bag(fmt: str, tmp_path: Path) -> None:
    args = ['lego-inner', '--jitter', '0.2', '--drop', '0.02', '--seed', '5']
    assert simulate_main([*args, '-o', str(tmp_path / 'direct'), '--truth',
                          str(tmp_path / 'direct.csv')]) == 0
    assert simulate_main([*args, '--format', fmt, '-o', str(tmp_path / 'export'), '--truth',
                          str(tmp_path / 'truth.csv')]) == 0
    assert csv2bag_main([str(tmp_path / 'export'), '-o', str(tmp_path / 'bag')]) == 0
    direct = read_imu_bag(tmp_path / 'direct').recording
    via = read_imu_bag(tmp_path / 'bag').recording
    truth = read_trajectory_csv(tmp_path / 'truth.csv')
    assert np.isin(via.stamp_ns, truth['t']).all()  # track --truth pairs them exactly
    assert via.stamp_ns.shape == direct.stamp_ns.shape
    assert np.abs(via.stamp_ns - direct.stamp_ns).max() <= 1_000  # text keeps ~1 µs or better
    tol = 1e-6 if fmt == 'phyphox' else 2e-5  # %.9E, or float32 as Sensor Logger writes
    assert np.allclose(via.gyro, direct.gyro, rtol=tol, atol=1e-7)
    assert np.allclose(via.accel, direct.accel, rtol=tol, atol=1e-6)
    direct_truth = read_trajectory_csv(tmp_path / 'direct.csv')
    assert np.allclose(truth['x'], direct_truth['x'], atol=1e-6)


@pytest.mark.parametrize('flag, value', [('--jitter', '0.5'), ('--drop', '-0.1'),
                                         ('--rate', '0'), ('--rest-after', '-1'),
                                         ('--tilt-shift-g', '0.5')])
def test_bad_options_get_one_error_line(flag: str, value: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture) -> None:
    assert simulate_main(['loop', '-o', str(tmp_path / 'b'), flag, value]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'error: {flag} must be') and err.count('\n') == 1
    assert not (tmp_path / 'b').exists()


def test_help_documents_every_scenario_and_its_biases(capsys: pytest.CaptureFixture) -> None:
    assert simulate_main(['--help']) == 0
    text = capsys.readouterr().out
    for name, sc in SCENARIOS.items():
        assert name in text
        assert ', '.join(f'{b:+.1f}' for b in sc.accel_bias_mg) in text
    for flag in ('--format', '--rest-after', '--tilt-shift-g', '--jitter', '--drop', '--seed',
                 '--rate', '--truth'):
        assert flag in text
