"""The phone clock mapper: robust offset, slewed not stepped, drift, clock steps."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from imu_planar_odom.bridge.clock import ClockMapper, DEADBAND_S, MAX_SLEW, SETTLE_S
import numpy as np
import pytest

PHONE0_NS = 1_700_000_000_000_000_000  # a phone's UTC stamp, ns
OFFSET_NS = 12_300_000_000  # true ROS − phone at PHONE0_NS, ns
PERIOD_NS = 10_000_000  # 100 Hz
BATCH = 20  # samples per batch: 200 ms


@dataclass(frozen=True)
class Run:
    """A simulated session: phone stamps, their true ROS times, the mapping and its state."""

    phone_ns: np.ndarray
    true_ns: np.ndarray
    mapped_ns: np.ndarray
    settled: np.ndarray  # per sample: mapped after the mapper had settled
    remap_ok: bool  # the previous batch mapped the same after the next observation
    mapper: ClockMapper


def simulate(seed: int, drift_ppm: float = 30.0, minutes: float = 10.0,
             stall_p: float = 0.02) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, int]]]:
    """
    Return phone stamps, true ROS times (ns) and batches (first, end, arrival ns).

    The phone clock is exact in its own time; ROS − phone is OFFSET_NS plus ``drift_ppm`` per
    s of phone time. A batch is sent at its newest sample and arrives an exponential delay
    (mean 20 ms) later, sometimes after a 500 ms stall, in order.
    """
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * 1e9 / PERIOD_NS)
    phone = PHONE0_NS + np.arange(n, dtype=np.int64) * PERIOD_NS
    true = phone + OFFSET_NS + np.round(drift_ppm * 1e-6 * (phone - PHONE0_NS)).astype(np.int64)
    batches, last_arrival = [], 0
    for first in range(0, n, BATCH):
        end = min(first + BATCH, n)
        delay = rng.exponential(20e6) + (500e6 if rng.random() < stall_p else 0.0)
        last_arrival = max(int(true[end - 1] + delay), last_arrival)
        batches.append((first, end, last_arrival))
    return phone, true, batches


@lru_cache(maxsize=None)
def run(seed: int, drift_ppm: float = 30.0, max_slew: float = MAX_SLEW) -> Run:
    """Feed a simulated session batch by batch: observe its newest stamp, then map it."""
    phone, true, batches = simulate(seed, drift_ppm)
    mapper = ClockMapper(max_slew=max_slew)
    mapped = np.zeros_like(phone)
    settled = np.zeros(len(phone), dtype=bool)
    remap_ok, previous = True, None
    for first, end, arrival in batches:
        assert not mapper.observe(int(phone[end - 1]), arrival)
        if previous is not None and settled[previous[0]]:
            remap_ok &= all(mapper.to_ros(int(phone[i])) == mapped[i] for i in previous)
        mapped[first:end] = [mapper.to_ros(p) for p in phone[first:end].tolist()]
        settled[first:end] = mapper.settled
        previous = (first, end - 1)
    return Run(phone, true, mapped, settled, remap_ok, mapper)


@pytest.mark.parametrize('seed, drift_ppm', [(1, 30.0), (2, -30.0)])
def test_mapped_stamps_are_within_a_few_ms_of_ros_time(seed: int, drift_ppm: float) -> None:
    r = run(seed, drift_ppm)
    err = (r.mapped_ns - r.true_ns)[r.settled]
    assert r.settled.mean() > 0.99
    # Right after settling: the smallest delay of the first 2 s (10 batches), a few ms.
    assert np.abs(err).max() < 10e6
    # Once the slew has taken up the settling error, what is left is the smallest delay of the
    # window (0.2 ms on average: the minimum of 100 delays of mean 20 ms), plus up to the
    # deadband the drift may build up before the offset is retargeted.
    later = r.phone_ns[r.settled] > r.phone_ns[0] + 20e9
    assert np.abs(err[later]).max() < 3e6
    assert abs(err[later].mean()) < DEADBAND_S * 1e9 / 2 + 0.5e6
    assert abs(r.mapper.offset_ns - int(r.true_ns[-1] - r.phone_ns[-1])) < 3e6
    assert r.mapper.rejected == 0 and r.mapper.resets == 0


@pytest.mark.parametrize('seed, drift_ppm', [(1, 30.0), (2, -30.0)])
def test_spacing_equals_the_phones_within_max_slew(seed: int, drift_ppm: float) -> None:
    r = run(seed, drift_ppm)
    mapped, phone = r.mapped_ns[r.settled], r.phone_ns[r.settled]
    dt = np.diff(phone)
    spacing_error = np.abs(np.diff(mapped) - dt)
    assert np.all(spacing_error <= MAX_SLEW * dt + 2)  # 2 ns: integer rounding
    assert np.all(np.diff(mapped) > 0)
    assert r.remap_ok  # a stamp's mapping does not move once observed


def test_without_drift_the_spacing_is_exactly_the_phones() -> None:
    # The estimate wanders by a fraction of a ms (the window minimum of random delays): inside
    # the deadband, so after settling every published step equals the phone's, to the ns.
    r = run(4, 0.0)
    mapped, phone = r.mapped_ns[r.settled], r.phone_ns[r.settled]
    assert np.array_equal(np.diff(mapped), np.diff(phone))
    assert np.abs(mapped - r.true_ns[r.settled]).max() < DEADBAND_S * 1e9 + 1.5e6


def test_with_drift_the_offset_is_retargeted_rarely() -> None:
    # 30 ppm over 10 min is 18 ms: about 9 retargets of 2 ms, each slewed over 2 s; in between
    # the spacing is the phone's exactly.
    r = run(1, 30.0)
    mapped, phone = r.mapped_ns[r.settled], r.phone_ns[r.settled]
    exact = np.diff(mapped) == np.diff(phone)
    assert 0.9 < exact.mean() < 1.0


def test_zero_slew_keeps_the_phones_spacing_exactly() -> None:
    r = run(3, 30.0, max_slew=0.0)
    mapped, phone = r.mapped_ns[r.settled], r.phone_ns[r.settled]
    assert np.array_equal(np.diff(mapped), np.diff(phone))
    # Frozen at the settled value, the offset falls behind the drift: 30 ppm × 10 min = 18 ms.
    err = mapped - r.true_ns[r.settled]
    assert np.abs(err[:100]).max() < 10e6
    assert abs(r.mapper.estimate_ns - r.mapper.offset_ns) > 10e6


@pytest.mark.parametrize('seed, drift_ppm', [(1, 30.0), (2, -30.0)])
def test_drift_is_estimated(seed: int, drift_ppm: float) -> None:
    mapper = run(seed, drift_ppm).mapper
    assert mapper.drift_ppm == pytest.approx(drift_ppm, abs=10.0)
    line = mapper.describe()
    assert '\n' not in line and ' s ' in line and ' ppm ' in line and 'settled' in line


def test_drift_is_unknown_in_the_first_minute() -> None:
    phone, _, batches = simulate(4, minutes=0.9)
    mapper = ClockMapper()
    for _, end, arrival in batches:
        mapper.observe(int(phone[end - 1]), arrival)
    assert mapper.settled and mapper.drift_ppm is None
    assert 'drift unknown' in mapper.describe()


def test_settling_jumps_then_slews() -> None:
    mapper = ClockMapper()
    t0 = PHONE0_NS
    mapper.observe(t0, t0 + OFFSET_NS + 300_000_000)  # the first sample, stalled
    assert mapper.offset_ns == OFFSET_NS + 300_000_000 and not mapper.settled
    mapper.observe(t0 + 10**9, t0 + 10**9 + OFFSET_NS + 1_000_000)
    assert mapper.offset_ns == OFFSET_NS + 1_000_000  # jumped
    t = t0 + int(SETTLE_S * 1e9)
    mapper.observe(t, t + OFFSET_NS + 1_000_000)
    assert mapper.settled
    # 5 ms less 1 s later: from there the offset slews by 1 ms per s, for 5 s.
    mapper.observe(t + 10**9, t + 10**9 + OFFSET_NS - 4_000_000)
    assert mapper.estimate_ns == OFFSET_NS - 4_000_000
    assert mapper.to_ros(t + 10**9) == t + 10**9 + OFFSET_NS + 1_000_000
    assert mapper.to_ros(t + 3 * 10**9) == t + 3 * 10**9 + OFFSET_NS - 1_000_000
    assert mapper.to_ros(t + 6 * 10**9) == t + 6 * 10**9 + OFFSET_NS - 4_000_000
    assert mapper.to_ros(t + 60 * 10**9) == t + 60 * 10**9 + OFFSET_NS - 4_000_000


def test_phone_raw_keeps_the_phones_stamps() -> None:
    phone, true, batches = simulate(5, minutes=1.5)
    mapper = ClockMapper('phone_raw')
    assert mapper.to_ros(PHONE0_NS) == PHONE0_NS  # even before any observation
    for first, end, arrival in batches:
        assert not mapper.observe(int(phone[end - 1]), arrival)
        assert [mapper.to_ros(p) for p in phone[first:end].tolist()] == phone[first:end].tolist()
    assert mapper.mode == 'phone_raw' and mapper.offset_ns == 0
    # The offset is still measured for the log (an NTP-synced phone would show its latency).
    assert abs(mapper.estimate_ns - int(true[-1] - phone[-1])) < 1.5e6
    assert 'phone_raw' in mapper.describe()


def settled_mapper(seconds: float = 30.0) -> tuple[ClockMapper, int, np.random.Generator]:
    """Return a mapper settled on OFFSET_NS, the next phone stamp and the RNG."""
    rng = np.random.default_rng(6)
    mapper = ClockMapper()
    t = PHONE0_NS
    for _ in range(int(seconds * 5)):
        assert not mapper.observe(t, t + OFFSET_NS + int(rng.exponential(20e6)))
        t += 200_000_000
    return mapper, t, rng


def test_a_phone_clock_stepping_ahead_is_flagged_at_once() -> None:
    mapper, t, rng = settled_mapper()
    before = mapper.offset_ns
    step = 5 * 10**9  # the phone's clock jumps 5 s ahead: ROS − phone drops by 5 s
    assert mapper.observe(t + step, t + OFFSET_NS + int(rng.exponential(20e6)))
    assert mapper.reset_needed and 'reset needed' in mapper.describe()
    assert mapper.offset_ns == before and mapper.rejected == 1
    mapper.reset()
    assert not mapper.reset_needed and not mapper.settled
    for _ in range(20):
        t += 200_000_000
        assert not mapper.observe(t + step, t + OFFSET_NS + int(rng.exponential(20e6)))
    assert mapper.settled and abs(mapper.offset_ns - (OFFSET_NS - step)) < 20e6
    assert mapper.resets == 1


def test_a_phone_clock_stepping_back_is_flagged_once_it_persists() -> None:
    mapper, t, rng = settled_mapper()
    step = 5 * 10**9  # the phone's clock jumps 5 s back: ROS − phone grows by 5 s
    flags = []
    for _ in range(25):
        flags.append(mapper.observe(t - step, t + OFFSET_NS + int(rng.exponential(20e6))))
        t += 200_000_000
    assert not flags[0] and flags[-1] and mapper.reset_needed
    assert abs(mapper.offset_ns - OFFSET_NS) < 5e6  # the mapping was left alone


def test_a_network_stall_is_not_a_clock_step() -> None:
    mapper, t, rng = settled_mapper()
    before = mapper.offset_ns
    # 2.5 s without packets, then the queued batches arrive at once.
    arrival = t + OFFSET_NS + 2_500_000_000
    for _ in range(13):
        assert not mapper.observe(t, arrival + int(rng.exponential(1e6)))
        t += 200_000_000
    for _ in range(20):
        assert not mapper.observe(t, t + OFFSET_NS + int(rng.exponential(20e6)))
        t += 200_000_000
    assert mapper.rejected > 0 and not mapper.reset_needed
    assert abs(mapper.offset_ns - before) < 5e6


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match='unknown clock mode'):
        ClockMapper('raw')
    with pytest.raises(ValueError, match='max_slew'):
        ClockMapper(max_slew=1.0)
    with pytest.raises(ValueError, match='window_s'):
        ClockMapper(window_s=0.0)
    mapper = ClockMapper()
    assert mapper.offset_ns is None and mapper.estimate_ns is None and mapper.drift_ppm is None
    assert 'no observation' in mapper.describe()
    with pytest.raises(RuntimeError):
        mapper.to_ros(PHONE0_NS)
