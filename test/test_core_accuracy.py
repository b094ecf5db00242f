"""Accuracy against synthetic ground truth (seeded), and the paper's findings."""

from __future__ import annotations

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.sim.motion import circle, loop, SensorErrors, simulate, straight
import numpy as np
import pytest

# iPhone-4-like levels: accelerometer bias within ±20 mg, small filtered gyro bias.
ERRORS = SensorErrors(accel_bias=(0.06, -0.05, 0.1), gyro_bias=(0.002, -0.001, 0.005),
                      accel_noise=0.01, gyro_noise=0.002)


def _errors(motion, algorithm: int, seed: int = 11, **kw) -> tuple[np.ndarray, object]:
    """Return the position error (m) at every output row, and the trajectory."""
    rec, truth = simulate(motion, errors=ERRORS, seed=seed, **kw)
    tr = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                      TrackerConfig(algorithm=algorithm)).trajectory
    idx = np.searchsorted(truth.stamp_ns, tr.stamp_ns)
    return np.hypot(tr.x - truth.x[idx], tr.y - truth.y[idx]), tr, truth, idx


@pytest.mark.parametrize('algorithm, tolerance', [(1, 0.05), (2, 0.3)])
def test_straight_run_matches_truth(algorithm: int, tolerance: float) -> None:
    err, tr, truth, idx = _errors(straight(v_max=0.5, t_cruise=3.0), algorithm)
    assert truth.x[-1] == pytest.approx(2.0, rel=1e-3)
    # 2 m run, biases removed over 1 s of rest. Algorithm 2 takes its heading from arg V while
    # V is still tiny and noisy: a few degrees off for the whole run (the paper's finding).
    assert err.max() < tolerance
    assert tr.d[-1] == pytest.approx(truth.d[-1], abs=0.05)


def test_wheel_of_22_cm_traced_as_circles() -> None:
    motion = circle(radius=0.22, v_max=1.0, turns=10.0)
    err, tr, truth, idx = _errors(motion, 1)
    # Fit a circle to the cruise part: centre and radius (algebraic least squares).
    cruise = (tr.v > 0.95)
    x, y = tr.x[cruise], tr.y[cruise]
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    cx, cy, c = np.linalg.lstsq(a, x * x + y * y, rcond=None)[0]
    cx, cy = cx / 2.0, cy / 2.0
    radius = np.sqrt(c + cx * cx + cy * cy)
    assert radius == pytest.approx(0.22, abs=0.01)
    assert np.hypot(cx, cy - 0.22) < 0.05  # "little offset in the central point"
    assert tr.yaw[-1] - tr.yaw[0] == pytest.approx(truth.yaw[-1] - truth.yaw[0], abs=0.1)


def test_algorithm_1_far_better_than_algorithm_2() -> None:
    results = {}
    for alg in (1, 2):
        err, *_ = _errors(loop(), alg, seed=21)
        results[alg] = err.max()
    assert results[1] < 0.1
    assert results[2] > 3.0 * results[1]


def test_uncompensated_bias_drifts_quadratically() -> None:
    # Eq. (1): an uncompensated a_fwd bias Δa gives a path error of Δa·t²/2.
    rec, truth = simulate(straight(), errors=SensorErrors(accel_bias=(0.0, 0.05, 0.0)))
    tr = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory
    assert tr.x[-1] == pytest.approx(truth.x[-1], abs=1e-2)  # bias measured and removed
    cfg = TrackerConfig()
    rec2, _ = simulate(straight(), errors=SensorErrors(accel_bias=(0.0, 0.05, 0.0)),
                       rest_s=cfg.rest_duration + 0.01)
    accel = rec2.accel.copy()
    accel[:, 1] -= 0.05  # calibrate on a clean rest ...
    n_rest = int(cfg.rest_duration * 100) + 1
    accel[n_rest:, 1] += 0.05  # ... then the bias appears
    tr2 = track_arrays(rec2.stamp_ns, accel, rec2.gyro, cfg).trajectory
    t = (tr2.stamp_ns[-1] - tr2.stamp_ns[0]) * 1e-9
    assert tr2.x[-1] - truth.x[-1] == pytest.approx(0.5 * 0.05 * t * t, rel=0.05)


def test_covariance_grows_and_covers_the_error() -> None:
    err, tr, *_ = _errors(loop(), 1, seed=5)
    assert np.all(np.diff(tr.var_xy) >= 0) and np.all(np.diff(tr.var_yaw) >= 0)
    assert np.all(err <= 3.0 * np.sqrt(tr.var_xy) + 1e-3)
