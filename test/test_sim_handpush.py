"""The simulator's tilt (a rotation), vibration, lateral motion and the ``handpush`` scenario."""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

from imu_planar_odom.cli.simulate import main as simulate_main
from imu_planar_odom.io.bag_reader import read_imu_bag
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
from imu_planar_odom.sim.attitude import (body_rate, gravity_direction, ideal_accel,
                                          ideal_gyro, rotation)
from imu_planar_odom.sim.handpush import HANDPUSH_LEGS, leg_intervals
from imu_planar_odom.sim.motion import (G, ideal_readings, Motion, moving_intervals,
                                        SpeedProfile, truth_at)
from imu_planar_odom.sim.perturb import highpass, perturb, Perturbation, vibration_level
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import scenario_motion, SCENARIOS, simulate_scenario
import numpy as np
import pytest

SEEDS = range(10)
#: The seeds CI runs; the others are marked ``full`` (benchmarks/full_tests.py runs them).
CI_SEEDS = 3
SEED_PARAMS = [pytest.param(seed, marks=pytest.mark.full) if seed >= CI_SEEDS else seed
               for seed in SEEDS]
GYRO_BIAS = np.asarray(SCENARIOS['handpush'].gyro_bias)
ACCEL_BIAS = np.asarray(SCENARIOS['handpush'].model.accel_bias)
OFF = {'tilt_deg': 0.0, 'settle_deg': 0.0, 'rest_tilt_deg': (0.0, 0.0),
       'vibration_accel': 0.0, 'vibration_gyro': 0.0}


def since_start(stamp_ns: np.ndarray, sampling: Sampling) -> np.ndarray:
    """Return the time since the motion start, s."""
    return (stamp_ns - sampling.motion_start_ns) * 1e-9


def test_body_rate_is_the_derivative_of_the_rotation() -> None:
    def angles(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return 0.7 * np.sin(1.3 * t), 0.2 * np.sin(2.1 * t), -0.3 * np.cos(1.7 * t)

    def r_wp(t: float) -> np.ndarray:
        yaw, roll, pitch = angles(np.array([t]))
        c, s = math.cos(yaw[0]), math.sin(yaw[0])
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rotation(roll, pitch)[0]

    t = np.linspace(0.0, 2.0, 11)
    _, roll, pitch = angles(t)
    w = body_rate(0.7 * 1.3 * np.cos(1.3 * t), roll, pitch, 0.2 * 2.1 * np.cos(2.1 * t),
                  0.3 * 1.7 * np.sin(1.7 * t))
    h = 1e-6
    for i, k in enumerate(t):  # the vee of R_WPᵀ·dR_WP/dt
        skew = r_wp(k).T @ (r_wp(k + h) - r_wp(k - h)) / (2 * h)
        assert np.allclose([skew[2, 1], skew[0, 2], skew[1, 0]], w[i], atol=1e-8)
    # At rest the accelerometer reads R_LPᵀ·g ẑ.
    assert np.allclose(gravity_direction(roll, pitch),
                       np.einsum('nij,i->nj', rotation(roll, pitch), [0.0, 0.0, 1.0]))


def test_lateral_motion_has_its_centripetal_terms_and_truth() -> None:
    w0, v0 = 0.5, 0.2
    prof = SpeedProfile(((0.0, 1.0, v0), (3.0, 4.0, -v0)))
    m = Motion('crab', 4.0, prof.speed, prof.accel, lambda t: np.full_like(t, w0),
               lateral_speed=lambda t: 0.5 * prof.speed(t),
               lateral_accel=lambda t: 0.5 * prof.accel(t))
    t = np.array([2.0])
    a_fwd, a_left, _ = ideal_readings(m, t)
    assert a_fwd[0] == pytest.approx(-0.5 * v0 * w0) and a_left[0] == pytest.approx(v0 * w0)
    tr = truth_at(m, np.arange(0, 4_200_000_000, 1_000_000), 0)
    # The world velocity turns with the heading: speed hypot(v, v_left) along the path.
    assert tr.d[2000] - tr.d[1500] == pytest.approx(0.5 * math.hypot(v0, 0.5 * v0), rel=1e-6)
    step = np.hypot(np.diff(tr.x), np.diff(tr.y))[1500:2000].sum()
    assert step == pytest.approx(tr.d[2000] - tr.d[1500], rel=1e-6)
    assert moving_intervals(m) == ((0.0, 4.0),)


@pytest.mark.parametrize('seed', SEED_PARAMS)
def test_gyro_integrates_to_the_truth_tilt(seed: int) -> None:
    sampling = Sampling(seed=seed)
    motion = scenario_motion('handpush', sampling)
    stamps = np.arange(-1_000_000_000, int((motion.duration + 1.0) * 1e9), 1_000_000)
    t = stamps * 1e-9
    truth = truth_at(motion, stamps, 0)
    g = ideal_gyro(motion, t)
    dt = np.diff(t)
    for axis, angle in ((0, truth.pitch), (1, truth.roll)):
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:, axis] + g[:-1, axis]) * dt)])
        assert np.abs(integral - angle).max() < 1e-4
    # The recorded gyroscope (noise, 70 mdeg/s digits) too, over each push.
    run = simulate_scenario('handpush', sampling)
    ts = since_start(run.recording.stamp_ns, sampling)
    rate = run.recording.gyro - GYRO_BIAS
    for t0, t1 in leg_intervals():
        k = np.flatnonzero((ts > t0 - 0.05) & (ts < t1 + 0.05))
        dts = np.diff(ts[k])
        for axis, angle in ((0, run.truth.pitch), (1, run.truth.roll)):
            r = rate[k, axis]
            got = np.sum(0.5 * (r[1:] + r[:-1]) * dts)
            assert got == pytest.approx(angle[k[-1]] - angle[k[0]], abs=2.5e-3)


@pytest.mark.parametrize('seed', SEED_PARAMS)
def test_rest_accel_points_along_the_truth_tilt(seed: int) -> None:
    sampling = Sampling(seed=seed)
    run = simulate_scenario('handpush', sampling)
    t, tr = since_start(run.recording.stamp_ns, sampling), run.truth
    legs = leg_intervals()
    rests = [(-2.0, 0.0)] + [(b, a) for (_, b), (a, _) in zip(legs, legs[1:])]
    rests.append((legs[-1][1], legs[-1][1] + 2.0))
    tilts = []
    for a, b in rests:
        k = (t > a + 0.1) & (t < b - 0.1)
        assert not tr.moving[k].any()
        assert np.ptp(tr.roll[k]) == 0.0 and np.ptp(tr.pitch[k]) == 0.0
        mean = (run.recording.accel[k] - ACCEL_BIAS).mean(axis=0)
        expected = gravity_direction(tr.roll[k][:1], tr.pitch[k][:1])[0]
        assert np.linalg.norm(mean) == pytest.approx(G, abs=5e-3)
        assert math.acos(min(1.0, mean @ expected / np.linalg.norm(mean))) < 5e-4
        tilts.append((tr.roll[k][0], tr.pitch[k][0]))
    tilts = np.degrees(tilts)
    assert np.all(tilts[0] == 0.0)  # level before the first push
    assert np.all(np.hypot(*tilts[1:].T) <= 0.4 + 1e-9)
    assert np.all(np.hypot(*tilts[1:].T) >= 0.12 - 1e-9)  # each stop settles differently
    # Each push tilts the phone by 0.3-1.5 deg on top of its rest tilts.
    for (t0, t1), before, after in zip(legs, tilts, tilts[1:]):
        k = np.flatnonzero((t > t0) & (t < t1))
        mid = k[np.argmin(np.abs(t[k] - 0.5 * (t0 + t1)))]
        bump = np.degrees([tr.roll[mid], tr.pitch[mid]]) - 0.5 * (before + after)
        assert 0.29 < np.hypot(*bump) < 1.51


@pytest.mark.parametrize('seed', SEED_PARAMS)
def test_vibration_level_while_moving_and_not_at_rest(seed: int) -> None:
    sampling = Sampling(seed=seed)
    run = simulate_scenario('handpush', sampling)
    rec, tr = run.recording, run.truth
    level_a = vibration_level(rec.stamp_ns, rec.accel, tr.moving)
    level_g = vibration_level(rec.stamp_ns, rec.gyro, tr.moving)
    assert 0.11 < level_a < 0.19 and 0.024 < level_g < 0.04
    t = since_start(rec.stamp_ns, sampling)
    for t0, t1 in leg_intervals():  # every push within the table recordings' bands
        k = (t > t0) & (t < t1)
        assert 0.09 < vibration_level(rec.stamp_ns, rec.accel, k) < 0.4
        assert 0.01 < vibration_level(rec.stamp_ns, rec.gyro, k) < 0.3
    far = np.ones(t.shape, dtype=bool)
    for t0, t1 in leg_intervals():
        far &= (t < t0 - 0.1) | (t > t1 + 0.1)
    assert vibration_level(rec.stamp_ns, rec.accel, far) < 0.03  # noise and digits only
    assert vibration_level(rec.stamp_ns, rec.gyro, far) < 0.005


@pytest.mark.parametrize('seed', SEED_PARAMS)
def test_vibration_displacement_is_bounded_and_zero_at_each_stop(seed: int) -> None:
    sampling = Sampling(seed=seed)
    shaky = scenario_motion('handpush', sampling)
    calm = SCENARIOS['handpush'].motion()
    stamps = np.arange(0, int((shaky.duration + 0.5) * 1e9), 1_000_000)
    a, b = truth_at(shaky, stamps, 0), truth_at(calm, stamps, 0)
    assert max(np.abs(a.x - b.x).max(), np.abs(a.y - b.y).max()) < 1e-4  # well below 1 mm
    for t0, t1 in leg_intervals():
        t = np.linspace(t0, t1, 200_001)
        for jittered, plain in ((shaky.speed, calm.speed),
                                (shaky.lateral_speed, calm.lateral_speed)):
            dv = jittered(t) - plain(t)
            assert abs(np.sum(0.5 * (dv[1:] + dv[:-1]) * np.diff(t))) < 1e-9
            assert abs(dv[0]) < 1e-12 and abs(dv[-1]) < 1e-12
        k = int(round(t1 * 1e3))
        assert a.x[k] == pytest.approx(b.x[k], abs=1e-6)
        assert a.y[k] == pytest.approx(b.y[k], abs=1e-6)
        assert abs(a.yaw[k]) < 1e-9  # the yaw jitter nets to zero over a push
    assert np.abs(a.yaw).max() < 1e-3


def test_handpush_layout_slow_ramp_and_end_pose() -> None:
    legs = {leg.name: leg for leg in HANDPUSH_LEGS}
    assert legs['slow ramp'].peak_accel < 0.12
    for leg in HANDPUSH_LEGS:
        if leg.name != 'slow ramp':
            assert 0.5 <= leg.peak_accel <= 2.0
        assert 0.2 <= abs(leg.distance) * (2 if leg.turn else 1) <= 0.8
    base = SCENARIOS['handpush'].motion()
    spans = dict(zip(legs, leg_intervals()))
    t0, t1 = spans['slow ramp']
    t = np.linspace(t0 - 1.0, t1, 20_001)
    a_fwd, a_left, _ = ideal_readings(base, t)
    assert np.hypot(a_fwd, a_left).max() < 0.12
    assert np.all(base.speed(t[t <= t0]) == 0.0)  # from a stop of 1.8 s
    run = simulate_scenario('handpush', Sampling(seed=4))
    tr, sampling = run.truth, Sampling(seed=4)
    total = since_start(run.recording.stamp_ns[-1], sampling)
    assert 20.0 < total + 2.0 < 30.0
    ts = since_start(tr.stamp_ns, sampling)

    def pose(at: float) -> np.ndarray:
        k = int(np.argmin(np.abs(ts - at)))
        return np.array([tr.x[k], tr.y[k]])

    assert np.allclose(pose(spans['push forward'][1]), [0.5, 0.0], atol=1e-5)
    # Sideways: along the phone's +x (base_link -y) without turning.
    assert np.allclose(pose(spans['sideways right'][1]), [0.5, -0.3], atol=1e-5)
    assert np.allclose(pose(spans['push back'][1]), [0.0, -0.3], atol=1e-5)
    start, end = spans['out and back']
    assert np.allclose(pose(end), pose(start), atol=1e-5)  # it comes back
    k = (ts > start) & (ts < end)
    assert tr.x[k].max() - tr.x[k][0] == pytest.approx(0.4, abs=1e-3)
    assert np.allclose([tr.x[-1], tr.y[-1]], [0.4, -0.1], atol=1e-5)
    assert np.abs(tr.yaw).max() < 1e-3
    assert tr.d[-1] == pytest.approx(2.7, abs=2e-3)
    moving = np.zeros(ts.shape, dtype=bool)
    for a, b in leg_intervals():
        moving |= (ts > a) & (ts < b)
    assert np.array_equal(tr.moving, moving)


def test_defaults_leave_the_other_scenarios_unchanged() -> None:
    for name in SCENARIOS:
        if name != 'handpush':
            assert not SCENARIOS[name].perturbation.active
            assert scenario_motion(name) is not None
    plain = simulate_scenario('straight', Sampling(rest_after_s=0.5))
    off = simulate_scenario('straight', Sampling(rest_after_s=0.5, **OFF))
    for a, b in ((plain.recording.accel, off.recording.accel),
                 (plain.recording.gyro, off.recording.gyro), (plain.truth.x, off.truth.x)):
        assert np.array_equal(a, b)
    assert plain.motion.roll is None and plain.motion.lateral_speed is None
    assert not plain.truth.roll.any() and not plain.truth.v_left.any()
    # Off in handpush too: a plain motion, no rotation.
    calm = simulate_scenario('handpush', Sampling(**OFF))
    assert calm.motion.roll is None
    assert np.abs(calm.recording.gyro[:, :2] - GYRO_BIAS[:2]).max() < 0.02


def test_tilt_and_vibration_on_another_scenario_from_sampling() -> None:
    sampling = Sampling(seed=7, tilt_deg=1.0, settle_deg=0.3, rest_tilt_deg=(0.5, -0.2),
                        vibration_accel=0.15, vibration_gyro=0.03)
    run = simulate_scenario('stopgo', sampling)
    tr, rec = run.truth, run.recording
    assert len(moving_intervals(run.motion)) == 5
    assert tr.x[-1] == pytest.approx(5.0, abs=1e-5) and abs(tr.y[-1]) < 1e-5
    before = since_start(rec.stamp_ns, sampling) < -0.1
    mean = (rec.accel[before] - np.asarray(SCENARIOS['stopgo'].model.accel_bias)).mean(axis=0)
    expected = gravity_direction(np.radians([0.5]), np.radians([-0.2]))[0] * G
    assert np.allclose(mean, expected, atol=4e-3)
    assert 0.1 < vibration_level(rec.stamp_ns, rec.accel, tr.moving) < 0.2
    again = simulate_scenario('stopgo', sampling)
    assert np.array_equal(again.recording.accel, rec.accel)
    other = simulate_scenario('stopgo', replace(sampling, seed=8))
    assert not np.array_equal(other.truth.roll, tr.roll)
    # Turning the vibration off keeps the tilt (within the tilt jitter, ~0.2 mrad).
    still = simulate_scenario('stopgo', replace(sampling, vibration_accel=0.0,
                                                vibration_gyro=0.0))
    assert np.abs(still.truth.roll - tr.roll).max() < 1e-3
    assert np.abs(still.truth.x - tr.x).max() < 1e-4


def test_tilt_only_and_forward_axis() -> None:
    base = SCENARIOS['straight'].motion()
    m = perturb(base, Perturbation(tilt_deg=2.0), seed=1, forward_axis='+x')
    t = np.linspace(0.0, m.duration, 5001)
    roll, pitch = m.roll(t), m.pitch(t)
    # Forward along the phone's +x: the push tilts about its y axis (roll), within 30 deg.
    assert np.abs(roll).max() > np.abs(pitch).max() * math.tan(math.radians(60))
    a = ideal_accel(m, t, '+x')
    assert np.allclose(np.linalg.norm(a[[0, -1]], axis=1), G)
    assert perturb(base, Perturbation(), seed=1) is base


def test_highpass_removes_the_mean_and_passes_the_band() -> None:
    stamps = np.arange(0, 10_000_000_000, 10_000_000)
    t = stamps * 1e-9
    values = np.stack([np.full(t.shape, 3.0), 0.2 * np.sin(2 * math.pi * 20.0 * t),
                       0.5 * t], axis=1)
    hp = highpass(stamps, values)[20:-20]
    assert np.abs(hp[:, 0]).max() < 1e-12 and np.abs(hp[:, 2]).max() < 1e-9
    assert np.sqrt(np.mean(hp[:, 1] ** 2)) == pytest.approx(0.2 / math.sqrt(2), rel=0.1)


def test_cli_writes_handpush_with_flags(tmp_path: Path) -> None:
    base = ['handpush', '--seed', '3']
    assert simulate_main([*base, '-o', str(tmp_path / 'b'), '--truth',
                          str(tmp_path / 'b.csv')]) == 0
    assert simulate_main([*base, '--format', 'phyphox', '-o', str(tmp_path / 'x'), '--truth',
                          str(tmp_path / 'x.csv')]) == 0
    bag = read_imu_bag(tmp_path / 'b').recording
    run = simulate_scenario('handpush', Sampling(seed=3))
    assert np.array_equal(bag.accel, run.recording.accel)
    truth, via = read_trajectory_csv(tmp_path / 'b.csv'), read_trajectory_csv(tmp_path / 'x.csv')
    assert np.allclose(truth['x'], via['x'], atol=1e-6)
    assert simulate_main(['straight', '-o', str(tmp_path / 's'), '--tilt-deg', '1',
                          '--vibration-accel', '0.1', '--vibration-gyro', '0.02',
                          '--rest-tilt-deg', '0.3', '0']) == 0
    gyro = read_imu_bag(tmp_path / 's').recording.gyro
    assert np.abs(gyro[:, 0] - GYRO_BIAS[0]).max() > 0.03


@pytest.mark.parametrize('flag, value', [('--tilt-deg', '11'), ('--settle-deg', '-1'),
                                         ('--vibration-accel', '6'),
                                         ('--vibration-gyro', '-0.1')])
def test_bad_tilt_and_vibration_options(flag: str, value: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture) -> None:
    assert simulate_main(['handpush', '-o', str(tmp_path / 'b'), flag, value]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'error: {flag} must be') and err.count('\n') == 1
    assert not (tmp_path / 'b').exists()
