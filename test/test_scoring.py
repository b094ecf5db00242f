"""Scoring a track against a ground truth (core.scoring) and reading truth CSVs."""

from __future__ import annotations

import math
from pathlib import Path

from imu_planar_odom.core.scoring import fit_circle, fit_turns, Reference, score_track, wrap_deg
from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv, write_pose_csv
import numpy as np
import pytest

T0 = 1_700_000_000_000_000_000


def line(n: int = 101, step_ns: int = 10_000_000) -> Reference:
    """Return a truth moving along +x at 1 m/s."""
    t = T0 + np.arange(n, dtype=np.int64) * step_ns
    x = (t - T0) * 1e-9
    return Reference(t, x, np.zeros(n), np.zeros(n), x.copy())


def test_identical_track_scores_zero() -> None:
    ref = line()
    s = score_track(ref, ref.stamp_ns, ref.x, ref.y, ref.yaw, ref.d)
    assert s.rmse_m == s.end_error_m == s.path_length_error_m == s.heading_error_deg == 0.0
    assert s.poses == 101 and s.unscored == 0


def test_offsets_and_interpolation_between_truth_rows() -> None:
    ref = line()
    stamps = ref.stamp_ns[:-1] + 5_000_000  # half way between truth rows
    x = (stamps - T0) * 1e-9
    s = score_track(ref, stamps, x, np.full(x.shape, 0.03), np.full(x.shape, 0.1), x + 0.2)
    assert s.rmse_m == pytest.approx(0.03) and s.end_error_m == pytest.approx(0.03)
    assert s.path_length_error_m == pytest.approx(0.2)
    assert s.path_length_error_pct == pytest.approx(100 * 0.2 / x[-1])
    assert s.heading_error_deg == pytest.approx(math.degrees(0.1))


def test_poses_outside_the_truth_are_counted_not_scored() -> None:
    ref = line()
    stamps = np.concatenate([ref.stamp_ns[:50], ref.stamp_ns[-1:] + np.arange(1, 4) * 10**7])
    x = np.zeros(stamps.shape)
    s = score_track(ref, stamps, x, x, x, x)
    assert s.poses == 50 and s.unscored == 3
    with pytest.raises(ValueError, match='inside the time span'):
        score_track(ref, stamps[-3:], x[:3], x[:3], x[:3], x[:3])


def test_heading_error_is_wrapped() -> None:
    assert wrap_deg(2 * math.pi + 0.1) == pytest.approx(math.degrees(0.1))
    assert wrap_deg(-math.pi) == 180.0
    ref = line()
    yaw = np.full(ref.x.shape, 4 * math.pi - 0.05)
    s = score_track(ref, ref.stamp_ns, ref.x, ref.y, yaw, ref.d)
    assert s.heading_error_deg == pytest.approx(math.degrees(-0.05))


def test_circle_fits() -> None:
    a = np.linspace(0, 2 * math.pi, 50, endpoint=False)
    cx, cy, r = fit_circle(0.3 + 0.22 * np.cos(a), -0.1 + 0.22 * np.sin(a))
    assert (cx, cy, r) == pytest.approx((0.3, -0.1, 0.22))
    # Three turns whose centre drifts by 1 cm per turn along x.
    yaw = np.linspace(0, 3 * 2 * math.pi, 600, endpoint=False)
    drift = 0.01 * yaw / (2 * math.pi)
    x, y = drift + 0.22 * np.sin(yaw), 0.22 - 0.22 * np.cos(yaw)
    fit = fit_turns(x, y, yaw)
    assert fit.turns == 2  # the last turn is not counted: it may be braking
    assert fit.radii == pytest.approx([0.22, 0.22], abs=2e-3)
    assert fit.centre_drift_m == pytest.approx(0.01, abs=1e-3)
    with pytest.raises(ValueError, match='one full turn'):
        fit_turns(x[:150], y[:150], yaw[:150])


def test_truth_csv_round_trip_and_errors(tmp_path: Path) -> None:
    ref = line(5)
    path = tmp_path / 't.csv'
    write_pose_csv(path, ref.stamp_ns + 7, ref.x, ref.y, ref.yaw, ref.x, ref.d)
    back = read_trajectory_csv(path)
    assert np.array_equal(back['t'], ref.stamp_ns + 7) and np.allclose(back['x'], ref.x)
    # A hand-made truth: fewer decimals, a BOM, CRLF, blank lines.
    path.write_bytes(b'\xef\xbb\xbft,x,y,yaw,v,d\r\n1700000000.5,1,2,0,0,0\r\n\r\n'
                     b'1700000001,2,2,0,0,1\r\n')
    back = read_trajectory_csv(path)
    assert back['t'].tolist() == [1_700_000_000_500_000_000, 1_700_000_001_000_000_000]
    cases = {
        'x,y\n1,2\n': (1, 'expected the header'),
        't,x,y,yaw,v,d\n1.0,a,0,0,0,0\n': (2, 'unparsable row'),
        't,x,y,yaw,v,d\n1.0,0,0,0,0\n': (2, 'expected 6 comma-separated values'),
        't,x,y,yaw,v,d\n1.0,0,0,0,0,0\n1.0,0,0,0,0,0\n': (3, 'is not after'),
        't,x,y,yaw,v,d\n1.0,nan,0,0,0,0\n': (2, 'not finite'),
    }
    for text, (number, message) in cases.items():
        path.write_text(text)
        with pytest.raises(InputError, match=message) as info:
            read_trajectory_csv(path)
        assert info.value.line == number
    with pytest.raises(InputError, match='cannot read'):
        read_trajectory_csv(tmp_path / 'missing.csv')
