"""
The soak, short: 6 minutes of 100 Hz through the node in-process; counts and memory only.

The harness is the benchmarks' (``benchmarks/soak_harness.py``); the hour-long soak and its
flat-cost figure are a benchmark (``benchmarks/bench_soak.py``): times on shared machines are
noise, so this test asserts what does not depend on them.
"""

from __future__ import annotations

from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

from soak_harness import FLAT_MEMORY_MAX, run_soak  # noqa: E402


@pytest.mark.slow
def test_six_minutes_lose_nothing_and_memory_stays_flat_once_the_path_is_capped() -> None:
    r = run_soak(6.0, params={'path_max_poses': 300})
    assert r.sent == r.received == 36_300  # imu_qos reliable: nothing lost
    c = r.counts
    assert sum(c.values()) == r.received  # every message has exactly one fate
    assert c['calibrating'] + c['calibrated'] == 101 and c['gap'] == c['non_finite'] == 0
    assert r.odometry == r.odometry_expected
    assert c['stationary'] > 0.2 * r.received  # it stopped once a minute
    assert r.cap_block == 0 and 150 <= r.path_poses <= 300
    assert r.memory_ratio <= FLAT_MEMORY_MAX
