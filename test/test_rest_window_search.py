"""The rest-window search over growing prefixes finds what one pass over the whole array finds."""

from __future__ import annotations

from imu_planar_odom.core import bias as bias_mod
from imu_planar_odom.core.config import TrackerConfig
import numpy as np
import pytest


def recording(segments: list[tuple[str, int]], seed: int) -> tuple[np.ndarray, ...]:
    """Return stamps, accel and gyro at 100 Hz of ``(kind, samples)`` segments."""
    rng = np.random.default_rng(seed)
    accel, gyro = [], []
    for kind, n in segments:
        a = rng.normal(0, 0.01, (n, 3))
        g = rng.normal(0, 0.001, (n, 3))
        if kind == 'move':
            a += rng.normal(0, 1.0, (n, 3))
            g += rng.normal(0, 0.5, (n, 3))
        a[:, 2] += -9.81 if kind == 'down' else 9.81
        accel.append(a)
        gyro.append(g)
    a, g = np.concatenate(accel), np.concatenate(gyro)
    t = 1_700_000_000_000_000_000 + np.arange(a.shape[0], dtype=np.int64) * 10_000_000
    return t, a, g


@pytest.mark.parametrize('segments', [
    [('rest', 400), ('move', 60000)],
    [('move', 20000), ('rest', 400), ('move', 1000)],
    [('move', 300), ('down', 500), ('move', 70000), ('rest', 300), ('move', 10)],
    [('down', 90000), ('rest', 200)],
    [('move', 80000)],
    [('rest', 10)],
])
def test_prefix_search_equals_one_pass(segments: list[tuple[str, int]]) -> None:
    t, a, g = recording(segments, len(segments))
    cfg = TrackerConfig()
    got = bias_mod.find_rest_window(t, a, g, cfg)
    want = bias_mod._first_rest_window(t, a, g, cfg)
    if want[1] is None:
        assert got[1] is None and got[0] == want[0] == t.shape[0]
    else:
        assert got[0] == want[0] and got[1] == want[1]
    assert got[2] == want[2]
