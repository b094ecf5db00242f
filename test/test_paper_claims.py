"""
The paper's findings, on the simulator with fixed seeds and the paper's method only.

"The paper's method" is pinned in :data:`PAPER_CONFIG`: biases averaged over the first rest
window and nothing else, so that later bias modes cannot change what these tests check.
"""

from __future__ import annotations

from dataclasses import replace
import math

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.core.scoring import fit_turns, Reference, score_track
from imu_planar_odom.sim.experiments import heading_drift_at_rest
from imu_planar_odom.sim.motion import G
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import SCENARIOS, simulate_scenario
import numpy as np
import pytest

#: Rest-window biases over 1 s (the paper: 100 samples), as the paper did it: no zero-velocity
#: updates, no other bias source.
PAPER_CONFIG = TrackerConfig(rest_duration=1.0, zupt=False)
SEED = 2026


def tracked(name: str, algorithm: int, sampling: Sampling | None = None
            ) -> tuple[object, object, object]:
    """Return (trajectory, score, result) of a scenario tracked with the paper's method."""
    run = simulate_scenario(name, sampling or Sampling(seed=SEED))
    rec, t = run.recording, run.truth
    result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                          replace(PAPER_CONFIG, algorithm=algorithm))
    # One calibration, the mean of the first rest window, and no bias change after it.
    assert len(result.biases) == 1 and result.final_bias == result.biases[0]
    tr = result.trajectory
    assert not tr.stationary.any()
    score = score_track(Reference(t.stamp_ns, t.x, t.y, t.yaw, t.d), tr.stamp_ns, tr.x, tr.y,
                        tr.yaw, tr.d)
    return tr, score, result


def test_wheel_traced_as_circles_of_22_cm() -> None:
    tr, _, _ = tracked('wheel', 1)
    circles = fit_turns(tr.x, tr.y, tr.yaw, 0.95, tr.v)
    assert circles.turns == 10
    assert abs(circles.overall[2] - 0.22) <= 0.02 * 0.22, circles.overall
    assert circles.centre_drift_m < 0.05


@pytest.mark.parametrize('name', ['lego-inner', 'wheel'])
def test_algorithm_1_beats_algorithm_2(name: str) -> None:
    rmse = {alg: tracked(name, alg)[1].rmse_m for alg in (1, 2)}
    assert rmse[1] < rmse[2]


def test_heading_drift_at_rest_small_once_compensated() -> None:
    assert SCENARIOS['lego-inner'].model.gyro_bias[2] == 5e-3  # what the paper measured
    compensated, uncompensated = heading_drift_at_rest(15.0, SEED)
    assert abs(compensated) < 0.5
    assert uncompensated == pytest.approx(math.degrees(5e-3 * 15.0), abs=0.3)  # about 4.3 deg


def test_uncompensated_forward_bias_drifts_as_half_a_t_squared() -> None:
    # Eq. (1): a forward offset Δa the rest cannot see (it appears when the motion starts)
    # puts the position off by Δa·t²/2 after t seconds of it.
    delta_g = 0.005
    shifted, _, _ = tracked('straight', 1, Sampling(seed=SEED, tilt_shift_g=delta_g))
    plain, _, _ = tracked('straight', 1, Sampling(seed=SEED))
    truth = simulate_scenario('straight', Sampling(seed=SEED)).truth
    idx = np.searchsorted(truth.stamp_ns, shifted.stamp_ns)
    err = shifted.x - truth.x[idx]
    t = (shifted.stamp_ns - Sampling().motion_start_ns) * 1e-9
    for when in (2.0, 4.0, 6.5):
        k = int(np.searchsorted(t, when))
        drift = 0.5 * delta_g * G * t[k] ** 2
        # What the offset adds, on the same noise: Δa·t²/2.
        assert shifted.x[k] - plain.x[k] == pytest.approx(drift, rel=0.05)
    # And the whole error, once the offset's drift dominates the 1 s rest's own residual.
    assert err[k] == pytest.approx(drift, rel=0.05)
