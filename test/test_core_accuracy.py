"""Accuracy against synthetic ground truth (seeded); the paper's findings: test_paper_claims."""

from __future__ import annotations

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.sim.motion import loop, SensorErrors, simulate, straight
import numpy as np
import pytest

# iPhone-4-like levels: accelerometer bias within ±20 mg, small filtered gyro bias.
ERRORS = SensorErrors(accel_bias=(0.06, -0.05, 0.1), gyro_bias=(0.002, -0.001, 0.005),
                      accel_noise=0.01, gyro_noise=0.002)


def _errors(motion, algorithm: int, seed: int = 11, **kw) -> tuple[np.ndarray, object]:
    """Return the position error (m) at every output row, and the trajectory."""
    rec, truth = simulate(motion, errors=ERRORS, seed=seed, **kw)
    tr = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                      TrackerConfig(algorithm=algorithm, zupt=False)).trajectory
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


def test_covariance_grows_and_covers_the_error() -> None:
    err, tr, *_ = _errors(loop(), 1, seed=5)
    # The heading only grows uncertain; the position's covariance may shrink as a loop closes
    # (a speed error returns the track to its start), so it need not be monotone.
    var_xy = np.linalg.eigvalsh(tr.cov.pose_matrix()[:, :2, :2])[:, -1]  # the larger one, m²
    assert np.all(np.diff(tr.cov.yaw_yaw) >= 0)
    assert var_xy[-1] > var_xy[len(tr) // 4] > 0
    assert np.all(err <= 3.0 * np.sqrt(var_xy) + 1e-3)
