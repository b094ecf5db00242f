"""The streaming pipeline: calibration, bad samples, gaps, time jumps, and its batch twin."""

from __future__ import annotations

import dataclasses
import math

from hypothesis import given, settings
from hypothesis import strategies as st
from imu_planar_odom.core.bias import MIN_REST_SAMPLES
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.errors import ConfigError
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.core.tracker import PlanarTracker, Status
from imu_planar_odom.sim.motion import circle, loop, SensorErrors, simulate, straight
import numpy as np
import pytest

ERRORS = SensorErrors(accel_bias=(0.05, -0.04, 0.1), gyro_bias=(0.001, -0.002, 0.006),
                      accel_noise=0.01, gyro_noise=0.002)


def _run(tracker: PlanarTracker, stamp_ns: np.ndarray, accel: np.ndarray,
         gyro: np.ndarray) -> list:
    """Feed every sample; return the updates."""
    return [tracker.step(int(t), *a.tolist(), *g.tolist())
            for t, a, g in zip(stamp_ns, accel, gyro)]


def _poses(updates: list) -> np.ndarray:
    """Return rows (stamp, x, y, yaw, v, d) of the updates that carry a pose."""
    return np.array([(u.stamp_ns, u.state.x, u.state.y, u.state.yaw, u.state.v, u.state.d)
                     for u in updates if u.state is not None])


def _faulty(seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return a loop recording with NaNs, repeated and backward stamps, a gap, and a loop-back."""
    rec, _ = simulate(loop(), errors=ERRORS, seed=seed)
    t, a, g = rec.stamp_ns.copy(), rec.accel.copy(), rec.gyro.copy()
    a[300, 1] = np.nan
    g[500, 2] = np.inf
    t[700] = t[699]             # repeated stamp
    t[800] = t[790]             # small step back
    t[1200:] += 2_000_000_000   # 2 s gap
    # A looping bag: the whole recording again, from its start.
    return (np.concatenate([t, rec.stamp_ns]), np.concatenate([a, rec.accel]),
            np.concatenate([g, rec.gyro]))


def test_bad_samples_are_counted_and_cannot_corrupt_the_state() -> None:
    t, a, g = _faulty()
    tracker = PlanarTracker(TrackerConfig())
    updates = _run(tracker, t, a, g)
    c = tracker.counters
    assert (c.non_finite, c.not_after, c.gaps, c.time_jumps, c.calibrations) == (2, 2, 1, 1, 2)
    assert c.received == len(t)
    poses = _poses(updates)
    assert np.isfinite(poses).all()
    statuses = [u.status for u in updates]
    assert statuses.count(Status.TIME_JUMP) == 1 and statuses.count(Status.GAP) == 1


def test_gap_is_not_integrated_across() -> None:
    rec, _ = simulate(straight(), errors=ERRORS, seed=1)
    t = rec.stamp_ns.copy()
    k = 400  # mid-cruise at 0.5 m/s
    t[k:] += 3_000_000_000
    tracker = PlanarTracker(TrackerConfig())
    updates = _run(tracker, t, rec.accel, rec.gyro)
    assert updates[k].status is Status.GAP and updates[k].state is None
    before, after = updates[k - 1].state, updates[k + 1].state
    # One 10 ms step after the gap, not 3 s of travel at 0.5 m/s.
    assert after.x - before.x == pytest.approx(0.01 * before.v, rel=0.05)


def test_time_jump_recalibrates_and_restarts_at_origin() -> None:
    t, a, g = _faulty()
    tracker = PlanarTracker(TrackerConfig())
    updates = _run(tracker, t, a, g)
    jump = next(i for i, u in enumerate(updates) if u.status is Status.TIME_JUMP)
    again = next(u for u in updates[jump:] if u.status is Status.CALIBRATED)
    assert (again.state.x, again.state.y, again.state.d) == (0.0, 0.0, 0.0)


def test_calibration_waits_for_stillness() -> None:
    # Start turning at once (no rest), then stop and rest: the window must skip the motion.
    # (A constant-velocity straight run would not do: it reads exactly like rest.)
    motion = circle(radius=0.5, v_max=0.5, turns=1.0)
    rec, _ = simulate(motion, rest_s=0.0, rest_after_s=3.0, errors=ERRORS, seed=2)
    tracker = PlanarTracker(TrackerConfig())
    updates = _run(tracker, rec.stamp_ns, rec.accel, rec.gyro)
    cal = next(u for u in updates if u.status is Status.CALIBRATED)
    motion_end_ns = rec.stamp_ns[0] + int(motion.duration * 1e9)
    # Only the last ~0.1 s of the smooth stop (|a| < 0.05 m/s²) can pass for rest.
    assert tracker.bias.start_ns >= motion_end_ns - 150_000_000
    assert tracker.bias.a_fwd == pytest.approx(-0.04, abs=0.015)
    assert tracker.bias.w_z == pytest.approx(0.006, abs=0.002)
    assert cal.stamp_ns - tracker.bias.start_ns >= 1_000_000_000


def test_biases_and_standard_errors() -> None:
    rec, _ = simulate(straight(), errors=ERRORS, seed=4, rest_s=3.0)
    tracker = PlanarTracker(TrackerConfig(rest_duration=2.0, zupt=False))  # the rest window's
    _run(tracker, rec.stamp_ns, rec.accel, rec.gyro)
    b = tracker.bias
    # +y forward: a_fwd = a_y, a_left = -a_x.
    assert b.a_fwd == pytest.approx(-0.04, abs=4 * b.a_fwd_se)
    assert b.a_left == pytest.approx(-0.05, abs=4 * b.a_left_se)
    assert b.w_z == pytest.approx(0.006, abs=4 * b.w_z_se)
    assert b.a_fwd_se == pytest.approx(0.01 / math.sqrt(b.samples), rel=0.2)
    assert b.samples == 201 and not b.tilt_exceeded


def test_face_down_is_refused_and_tilt_warned() -> None:
    rec, _ = simulate(straight(), errors=ERRORS, seed=5)
    down = rec.accel * np.array([1.0, -1.0, -1.0])  # rolled over: y and z flip
    tracker = PlanarTracker(TrackerConfig())
    updates = _run(tracker, rec.stamp_ns, down, rec.gyro)
    refused = [u for u in updates if u.status is Status.FACE_DOWN]
    assert refused and 'face-down' in refused[0].message and not tracker.calibrated
    tilted = rec.accel.copy()
    tilted[:, 0] += 9.81 * math.sin(math.radians(8.0))
    tracker = PlanarTracker(TrackerConfig(max_tilt_deg=5.0))
    _run(tracker, rec.stamp_ns, tilted, rec.gyro)
    assert tracker.bias.tilt_exceeded and tracker.bias.tilt_deg == pytest.approx(8.0, abs=0.3)


def test_reset_returns_to_calibration() -> None:
    rec, _ = simulate(straight(), errors=ERRORS, seed=6)
    tracker = PlanarTracker(TrackerConfig())
    _run(tracker, rec.stamp_ns[:600], rec.accel[:600], rec.gyro[:600])
    assert tracker.calibrated and tracker.state.x > 0.1
    tracker.reset()
    assert not tracker.calibrated and tracker.state is None
    u = tracker.step(int(rec.stamp_ns[600]), *rec.accel[600].tolist(), *rec.gyro[600].tolist())
    assert u.status is Status.CALIBRATING


@pytest.mark.parametrize('algorithm', [1, 2, 3])
@pytest.mark.parametrize('axis', ['+y', '-x'])
def test_offline_batch_equals_streaming(algorithm: int, axis: str) -> None:
    t, a, g = _faulty()
    if axis == '-x':  # re-mount: phone -x forward means body (fwd, left) = (-a_x, -a_y)
        a = np.stack([-a[:, 1], a[:, 0], a[:, 2]], axis=1)
    cfg = TrackerConfig(algorithm=algorithm, forward_axis=axis, zupt=False)  # batch form
    tracker = PlanarTracker(cfg)
    streamed = _poses(_run(tracker, t, a, g))
    result = track_arrays(t, a, g, cfg)
    tr = result.trajectory
    batch = np.stack([tr.stamp_ns, tr.x, tr.y, tr.yaw, tr.v, tr.d], axis=1)
    assert batch.shape == streamed.shape
    assert np.array_equal(batch[:, 0], streamed[:, 0])
    assert np.allclose(batch[:, 1:], streamed[:, 1:], rtol=1e-9, atol=1e-9)
    assert result.counters.as_dict() == tracker.counters.as_dict()
    assert set(tr.segment.tolist()) == {0, 1}


def test_config_rejects_bad_values() -> None:
    for field, value in [('algorithm', 4), ('forward_axis', 'z'), ('rest_duration', -1.0),
                         ('max_dt', float('nan')), ('algorithm', True)]:
        with pytest.raises(ConfigError, match=field):
            TrackerConfig(**{field: value})
    assert dataclasses.replace(TrackerConfig(), algorithm=2).algorithm == 2


def test_rest_window_never_bridges_a_gap() -> None:
    # Two still samples 30 s apart span the window but are not a rest of 1 s.
    rec, _ = simulate(straight(), errors=ERRORS, seed=7, rest_s=3.0)
    t = rec.stamp_ns.copy()
    t[50:] += 30_000_000_000  # a 30 s hole after 0.5 s of rest
    cfg = TrackerConfig(zupt=False)  # the rest window alone
    tracker = PlanarTracker(cfg)
    _run(tracker, t, rec.accel, rec.gyro)
    b = tracker.bias
    assert b.start_ns >= t[50] and b.samples >= 100  # calibrated after the hole, on 1 s


def test_rest_window_needs_ten_samples() -> None:
    rec, _ = simulate(straight(), rate_hz=5.0, errors=ERRORS, seed=8, rest_s=3.0)
    tracker = PlanarTracker(TrackerConfig(rest_duration=0.5))
    _run(tracker, rec.stamp_ns, rec.accel, rec.gyro)
    assert tracker.bias.samples == MIN_REST_SAMPLES  # 1.8 s at 5 Hz, not 3 samples in 0.5 s


@settings(deadline=None, max_examples=25)
@given(seed=st.integers(0, 2**31 - 1), algorithm=st.sampled_from([1, 2, 3]))
def test_random_faulty_streams_give_finite_ordered_poses(seed: int, algorithm: int) -> None:
    # Repeated and backward stamps, big jumps back, gaps, NaNs, face-down stretches, motion:
    # every pose is finite, one per calibration or integrated sample, and within a
    # calibration the stamps only go forward.
    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 2000))
    dt = rng.choice([10_000_000, 0, -5_000_000, 700_000_000, -3_000_000_000, 20_000_000], n,
                    p=[0.85, 0.03, 0.03, 0.03, 0.03, 0.03])
    t = (1_700_000_000_000_000_000 + np.cumsum(dt)).astype(np.int64)
    a = rng.normal(0.0, 0.01, (n, 3))
    a[:, 2] += 9.81
    k = int(rng.integers(0, n))
    a[k:k + int(rng.integers(0, 500)), 2] *= -1.0
    g = rng.normal(0.0, 0.003, (n, 3))
    m = int(rng.integers(0, n))
    a[m:m + 200, 1] += 0.5
    g[m:m + 200, 2] += 0.3
    a[rng.random(n) < 0.01, int(rng.integers(0, 3))] = np.nan
    cfg = TrackerConfig(algorithm=algorithm, rest_duration=0.3, zupt=False)
    result = track_arrays(t, a, g, cfg)
    tr, c = result.trajectory, result.counters
    assert c.received == n and len(result.biases) == c.calibrations
    assert len(tr) == c.calibrations + c.integrated
    cov = tr.cov
    for column in (tr.x, tr.y, tr.yaw, tr.v, tr.d, cov.x_x, cov.y_y, cov.yaw_yaw, cov.v_v):
        assert np.isfinite(column).all()
    assert np.all(cov.x_x >= 0.0) and np.all(cov.y_y >= 0.0) and np.all(cov.v_v >= 0.0)
    same = np.diff(tr.segment) == 0
    assert np.all(np.diff(tr.stamp_ns)[same] > 0)
    assert np.all(np.diff(tr.segment) >= 0)
