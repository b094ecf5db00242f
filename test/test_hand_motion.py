"""
Real hand motion on the simulator: tilt tracking, the adaptive stop test, segment smoothing.

The ``handpush`` scenario (pushes that tilt the phone by up to 1.5°, vibration while moving,
stops, sideways legs, an out-and-back and a slow ramp) over the seeds 0-9, through ``track``'s
own pipeline (:func:`~imu_planar_odom.core.offline.track_arrays`), against its ground truth.
"""

from __future__ import annotations

from dataclasses import replace
import math
import re

from hypothesis import given, settings, strategies as st
from imu_planar_odom.cli.track import main as track_main
from imu_planar_odom.core.config import check_value, REMOVED, TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.core.stationary import make_detector, StationaryDetector
from imu_planar_odom.params.guard import check_overrides
from imu_planar_odom.sim.motion import moving_intervals
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import simulate_scenario
import numpy as np
import pytest

SEEDS = range(10)
TILT = TrackerConfig(algorithm=3, tilt_tracking=True)
LEVEL = TrackerConfig(algorithm=3)
#: The handpush layout's slow ramp: its fourth leg (docs/simulator.md).
SLOW_RAMP = 3


def _runs() -> list[object]:
    """Return the handpush run of every seed."""
    return [simulate_scenario('handpush', Sampling(seed=seed)) for seed in SEEDS]


@pytest.fixture(scope='module')
def runs() -> list[object]:
    """Return the handpush run of each seed, simulated once for the module."""
    return _runs()


def _end_error(run: object, cfg: TrackerConfig) -> tuple[float, object]:
    """Return the published end pose's distance from the truth's, m, and the result."""
    rec, truth = run.recording, run.truth
    result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, cfg)
    tr = result.trajectory
    return float(math.hypot(tr.x[-1] - truth.x[-1], tr.y[-1] - truth.y[-1])), result


def _stop_stamps_ns(result: object) -> list[int]:
    """Return the stamps at which stops began, ns (from the result's stop messages)."""
    return [int(round(float(line.split(' s:')[0]) * 1e9)) for line in result.stops
            if re.search(r' s: stop \d+:', line)]


def test_tilt_tracking_ends_every_handpush_near_the_truth(runs: list[object]) -> None:
    errors = [_end_error(run, TILT)[0] for run in runs]
    print('end errors, tilt tracking:', ' '.join(f'{e:.3f}' for e in errors))
    assert max(errors) <= 0.04
    assert sum(e <= 0.03 for e in errors) >= 8


def test_the_level_model_cannot_follow_a_push_that_tilts(runs: list[object]) -> None:
    level = [_end_error(run, LEVEL)[0] for run in runs[:4]]
    tilt = [_end_error(run, TILT)[0] for run in runs[:4]]
    assert np.mean(level) > 5.0 * np.mean(tilt)


@pytest.mark.parametrize('cfg', [LEVEL, TILT], ids=['level', 'tilt'])
def test_the_slow_ramp_is_not_taken_for_a_stop(runs: list[object], cfg: TrackerConfig) -> None:
    """No stop begins while the slow ramp (at most 0.093 m/s²) moves faster than 1 cm/s."""
    for seed, run in zip(SEEDS, runs):
        t0, t1 = moving_intervals(run.motion)[SLOW_RAMP]
        truth = run.truth
        motion_start = truth.stamp_ns[np.argmax(truth.moving)]
        lo, hi = motion_start + int(t0 * 1e9), motion_start + int(t1 * 1e9)
        _, result = _end_error(run, cfg)
        for t in _stop_stamps_ns(result):
            k = min(int(np.searchsorted(truth.stamp_ns, t)), len(truth.stamp_ns) - 1)
            assert not (lo < t < hi and abs(truth.v[k]) > 0.01), (seed, (t - lo) * 1e-9)


def test_every_handpush_stop_is_found_with_tilt_tracking(runs: list[object]) -> None:
    for run in runs[:3]:
        _, result = _end_error(run, TILT)
        assert result.counters.stops == len(moving_intervals(run.motion)), result.stops


def test_a_vibrating_cruise_is_never_taken_for_rest() -> None:
    # 2 m straight at 0.5 m/s, shaken as a push shakes a phone.
    run = simulate_scenario('straight', Sampling(seed=5, vibration_accel=0.15,
                                                 vibration_gyro=0.03))
    (t0, t1), = moving_intervals(run.motion)
    motion_start = run.truth.stamp_ns[np.argmax(run.truth.moving)]
    for cfg in (LEVEL, TILT, replace(LEVEL, algorithm=1)):
        _, result = _end_error(run, cfg)
        assert all(t >= motion_start + int(t1 * 1e9) - int(0.3e9)
                   for t in _stop_stamps_ns(result)), result.stops


def test_a_smooth_cruise_reads_still_but_the_velocity_refuses_the_stop() -> None:
    """The IMU alone cannot tell a vibration-free cruise from rest; the velocity prior can."""
    run = simulate_scenario('straight', Sampling(seed=6))
    rec = run.recording
    (t0, t1), = moving_intervals(run.motion)
    motion_start = run.truth.stamp_ns[np.argmax(run.truth.moving)]
    result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, LEVEL)
    bias = result.biases[0]
    # The stillness test alone: the cruise (constant 0.5 m/s, no vibration) reads still.
    detector = make_detector(LEVEL, bias)
    cruise = ((rec.stamp_ns > motion_start + int(1.5e9))
              & (rec.stamp_ns < motion_start + int(3.5e9)))
    still = []
    for t, (ax, ay, az), (wx, wy, wz), on in zip(rec.stamp_ns.tolist(), rec.accel.tolist(),
                                                 rec.gyro.tolist(), cruise.tolist()):
        llr = detector.add(t, ax, ay, az, wx, wy, wz, ay - bias.a_fwd, -ax - bias.a_left)
        if on and llr is not None:
            still.append(llr > 0.0)
    assert np.mean(still) > 0.9
    # The pipeline: no stop before the motion ends.
    end = motion_start + int(t1 * 1e9) - int(0.3e9)
    assert all(t >= end for t in _stop_stamps_ns(result)), result.stops


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 2**31), n=st.integers(5, 60), shake=st.floats(0.0, 0.5))
def test_the_running_sums_equal_the_shoe_statistic(seed: int, n: int, shake: float) -> None:
    """S_a and S_w from the running sums equal Skog's formula over the window's samples."""
    rng = np.random.default_rng(seed)
    g = 9.81
    accel = np.array([0.1, -0.2, g]) + rng.normal(0.0, 0.01 + shake, (n + 7, 3))
    gyro = rng.normal(0.0, 0.002 + 0.1 * shake, (n + 7, 3))
    cfg = TrackerConfig(zupt_window=(n - 1) * 0.01)
    detector = StationaryDetector(cfg, g, 0.012, 0.002, (0.1, -0.2, g))
    bias = (0.001, -0.002, 0.003)
    detector.set_gyro_bias(*bias)
    stamps = 1_000_000_000 + 10_000_000 * np.arange(n + 7)
    for k in range(n + 7):
        detector.add(int(stamps[k]), *accel[k], *gyro[k], 0.0, 0.0)
    w = len(detector)
    a, om = accel[-w:], gyro[-w:]
    mean = a.mean(axis=0)
    s_a = (((a - g * mean / np.linalg.norm(mean)) ** 2).sum() / 0.012 ** 2)
    s_w = (((om - np.array(bias)) ** 2).sum() / 0.002 ** 2)
    got = detector.statistic()
    assert got[0] == pytest.approx(s_a, rel=1e-6, abs=1e-6)
    assert got[1] == pytest.approx(s_w, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize('name', sorted(REMOVED))
def test_a_removed_setting_names_its_replacement(name: str, capsys: pytest.CaptureFixture
                                                 ) -> None:
    assert 'was removed' in check_value(name, 0.1)
    refused, _ = check_overrides([name], ['zupt_window'], 'tracker')
    assert refused.startswith(f'parameter {name!r} was removed: ') and REMOVED[name] in refused
    flag = '--' + name.replace('_', '-')
    assert track_main(['in.mcap', '-o', 'out.csv', flag, '0.1']) == 2
    assert f'{flag} was removed: ' in capsys.readouterr().err
