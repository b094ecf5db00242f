"""
``PlanarTracker.take`` (runs of samples at once) equals ``step`` per sample, to the last bit.

``track_streaming`` with its fast path and without it must give the same poses, variances,
covariances, flags, counters, messages, stops and biases, compared with ``array_equal`` (no
tolerance), over the soak motion, the simulator's scenarios, bad input of every kind, other
settings and a start from a bias file.
"""

from __future__ import annotations

from dataclasses import fields, replace

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import OfflineResult, track_streaming
from imu_planar_odom.core.tracker import PlanarTracker
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import SCENARIOS, simulate_scenario
from imu_planar_odom.sim.soak import soak_chunks
import numpy as np
import pytest

COV = ('x_x', 'x_y', 'y_y', 'x_yaw', 'y_yaw', 'yaw_yaw', 'v_v', 'v_vl', 'vl_vl', 'v_w', 'vl_w',
       'w_w')


def soak(minutes: float, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the soak motion: stamps, accel, gyro."""
    parts = list(soak_chunks(minutes, 100.0, seed=seed))
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


def assert_same(a: OfflineResult, b: OfflineResult) -> None:
    """Assert two results are equal in every field, bit for bit."""
    ta, tb = a.trajectory, b.trajectory
    for f in fields(ta):
        if f.name == 'cov':
            continue
        x, y = getattr(ta, f.name), getattr(tb, f.name)
        assert x.dtype == y.dtype and np.array_equal(x, y), f.name
    for name in COV:
        assert np.array_equal(getattr(ta.cov, name), getattr(tb.cov, name)), name
    assert a.counters == b.counters
    assert a.messages == b.messages and a.stops == b.stops
    assert a.biases == b.biases and a.final_bias == b.final_bias


def both(t: np.ndarray, acc: np.ndarray, gyr: np.ndarray, cfg: TrackerConfig,
         **kwargs: object) -> OfflineResult:
    """Track with and without the fast path; assert equal; return the fast result."""
    fast = track_streaming(t, acc, gyr, cfg, fast=True, **kwargs)
    slow = track_streaming(t, acc, gyr, cfg, fast=False, **kwargs)
    assert_same(fast, slow)
    return fast


def test_the_soak_motion_with_its_stops_and_cruises() -> None:
    t, acc, gyr = soak(6.0)
    got = both(t, acc, gyr, TrackerConfig())
    assert got.counters.stops >= 6 and got.counters.stationary > 8_000


def test_most_samples_are_taken_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fast path is really used: few samples go through ``step``."""
    t, acc, gyr = soak(3.0)
    stepped = []
    real = PlanarTracker.step

    def counting(self: PlanarTracker, *args: float) -> object:
        stepped.append(1)
        return real(self, *args)
    monkeypatch.setattr(PlanarTracker, 'step', counting)
    track_streaming(t, acc, gyr, TrackerConfig())
    assert len(stepped) < 0.05 * t.shape[0]


@pytest.mark.parametrize('name', sorted(SCENARIOS))
@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_the_scenarios(name: str, rate: float) -> None:
    rec = simulate_scenario(name, Sampling(rate_hz=rate)).recording
    both(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig())


@pytest.mark.parametrize('change', [
    {'zupt_pose_correction': False}, {'zupt_window': 0.2}, {'zupt_window': 1.5},
    {'zupt_speed': 0.5}, {'zupt_accel_std_max': 0.01}, {'forward_axis': '-x'},
    {'max_dt': 0.015}, {'initial_yaw': 1.0}, {'algorithm': 3}, {'zupt': False}])
def test_other_settings(change: dict[str, object]) -> None:
    t, acc, gyr = soak(2.0, seed=5)
    both(t, acc, gyr, replace(TrackerConfig(), **change))


def test_bad_input_of_every_kind() -> None:
    t, acc, gyr = soak(3.0, seed=7)
    t, acc, gyr = t.copy(), acc.copy(), gyr.copy()
    acc[5000, 1] = np.nan  # non-finite, moving
    gyr[9000, 2] = np.inf
    acc[4100:4105, 0] += 3.0  # a knock during a stop
    t[12000] = t[11999]  # not after
    t[12500] = 0  # an unset stamp
    t[14000:] += 2_000_000_000  # a gap
    keep = np.ones(t.shape[0], dtype=bool)
    keep[6000:6003] = False  # samples lost
    t2 = np.concatenate([t[keep], t[keep][:3000]])  # the recording again: a time jump back
    acc2 = np.concatenate([acc[keep], acc[keep][:3000]])
    gyr2 = np.concatenate([gyr[keep], gyr[keep][:3000]])
    got = both(t2, acc2, gyr2, TrackerConfig())
    c = got.counters
    assert c.non_finite == 2 and c.not_after >= 1 and c.zero_stamp == 1
    assert c.gaps >= 1 and c.time_jumps == 1


def test_face_down_then_up_and_a_tilt() -> None:
    t, acc, gyr = soak(2.0, seed=9)
    acc = acc.copy()
    acc[:200, 2] *= -1.0  # face-down first: refused, then calibrates face-up
    acc[8000:9500, 0] += 0.4  # leaning: the window reads still but off its biases
    both(t, acc, gyr, TrackerConfig())


def test_from_a_bias_file() -> None:
    t, acc, gyr = soak(2.0, seed=11)
    cfg = TrackerConfig()
    first = track_streaming(t, acc, gyr, cfg, fast=False)
    both(t[500:], acc[500:], gyr[500:], cfg, start_bias=first.final_bias)
