"""The bridge's live merge gives csv2bag's merge of the same samples, whatever the bursts."""

from __future__ import annotations

from imu_planar_odom.bridge.live_merge import StreamingMerger
from imu_planar_odom.io.phone_csv.merge import build_recording, Stream
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import simulate_scenario
import numpy as np
import pytest


def feed_in_bursts(streams: object, seed: int, burst_s: float = 0.2) -> list:
    """Feed both sensors in bursts of about ``burst_s``, the gyroscope's sometimes first."""
    rng = np.random.default_rng(seed)
    merger = StreamingMerger()
    out = []
    t0 = int(min(streams.accel_ns[0], streams.gyro_ns[0]))
    end = int(max(streams.accel_ns[-1], streams.gyro_ns[-1]))
    edges = list(range(t0, end + 1, int(burst_s * 1e9))) + [end + 1]
    for lo, hi in zip(edges[:-1], edges[1:]):
        parts = [('a', (streams.accel_ns >= lo) & (streams.accel_ns < hi)),
                 ('g', (streams.gyro_ns >= lo) & (streams.gyro_ns < hi))]
        if rng.random() < 0.5:
            parts.reverse()
        for kind, sel in parts:
            if kind == 'a':
                for t, v in zip(streams.accel_ns[sel].tolist(), streams.accel[sel].tolist()):
                    merger.add_accel(t, *v)
            else:
                for t, v in zip(streams.gyro_ns[sel].tolist(), streams.gyro[sel].tolist()):
                    merger.add_gyro(t, *v)
        out += merger.pop_ready()
    return out, merger


@pytest.mark.parametrize('seed, jitter, drop', [(1, 0.0, 0.0), (2, 0.3, 0.0), (3, 0.2, 0.05)])
def test_live_merge_equals_the_batch_merge(seed: int, jitter: float, drop: float) -> None:
    run = simulate_scenario('loop', Sampling(seed=seed, jitter=jitter, drop=drop))
    s = run.streams
    batch = build_recording('simulated', Stream('accelerometer', 'a', s.accel_ns, s.accel),
                            Stream('gyroscope', 'g', s.gyro_ns, s.gyro), 'test', ('t',))
    live, merger = feed_in_bursts(s, seed)
    stamps = np.array([m.stamp_ns for m in live], dtype=np.int64)
    assert np.all(np.diff(stamps) > 0)  # in stamp order
    # Everything but the last gyroscope samples, which wait for an accelerometer sample.
    n = stamps.shape[0]
    assert n >= len(batch) - 2
    assert np.array_equal(stamps, batch.stamp_ns[:n])
    assert np.allclose([m.accel for m in live], batch.accel[:n], rtol=0, atol=1e-12)
    assert np.array_equal(np.array([m.gyro for m in live]), batch.gyro[:n])
    c = merger.counters
    assert c.merged == n and c.gyro == s.gyro_ns.shape[0] and c.accel == s.accel_ns.shape[0]


def test_late_and_repeated_samples_are_dropped_and_counted() -> None:
    merger = StreamingMerger()
    for k in range(10):
        merger.add_accel(k * 10_000_000, 0.0, 0.0, 9.8)
    for k in range(1, 9):
        merger.add_gyro(k * 10_000_000 + 1, 0.0, 0.0, 0.1)
    assert len(merger.pop_ready()) == 8
    merger.add_gyro(50_000_001, 0.0, 0.0, 0.1)  # already released
    merger.add_gyro(30_000_000, 0.0, 0.0, 0.1)  # out of order too
    merger.add_accel(20_000_000, 0.0, 0.0, 9.8)  # goes back in time
    c = merger.counters
    assert c.late + c.out_of_order == 3 and merger.pop_ready() == []
