"""Merging two sensor clocks onto one time base, and dialect round trips (property tests)."""

from __future__ import annotations

from pathlib import Path
import tempfile

from hypothesis import given, settings, strategies as st
from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv import read_recording
from imu_planar_odom.io.phone_csv.dialect import sniff_separator
from imu_planar_odom.io.phone_csv.merge import (build_recording, GAP_FACTOR, make_stream,
                                                MERGE_CHOICE)
import numpy as np
import pytest

SLOPE = np.array([1e-9, -2e-9, 3e-10])  # value change per ns of a linear accelerometer signal
T0 = 1_700_000_000 * 10**9


def stream(sensor: str, stamp: np.ndarray, values: np.ndarray):
    """Return a checked stream from raw stamps (ns) and values."""
    lines = np.arange(2, stamp.shape[0] + 2)
    return make_stream(sensor, f'{sensor}.csv', stamp, stamp, values, lines, 'time', 'ns')


def linear(stamp: np.ndarray) -> np.ndarray:
    """Return a signal linear in time, which linear interpolation must reproduce exactly."""
    return (stamp - T0)[:, None].astype(np.float64) * SLOPE + np.array([0.0, 0.0, 9.8])


def test_merge_is_on_gyro_stamps_inside_the_overlap() -> None:
    acc_t = T0 + np.arange(0, 1_000_000_000, 10_000_000)
    gyr_t = T0 - 30_000_000 + np.arange(0, 1_100_000_000, 9_000_000)
    gyr_v = np.random.default_rng(0).normal(size=(gyr_t.size, 3))
    rec = build_recording('generic', stream('accelerometer', acc_t, linear(acc_t)),
                          stream('gyroscope', gyr_t, gyr_v), 'absolute', ['a', 'g'])
    inside = (gyr_t >= acc_t[0]) & (gyr_t <= acc_t[-1])
    np.testing.assert_array_equal(rec.stamp_ns, gyr_t[inside])
    np.testing.assert_array_equal(rec.gyro, gyr_v[inside])
    np.testing.assert_allclose(rec.accel, linear(rec.stamp_ns), atol=1e-9)
    assert rec.time_base.startswith(MERGE_CHOICE)
    before, after = int((gyr_t < acc_t[0]).sum()), int((gyr_t > acc_t[-1]).sum())
    assert any(f'dropped {before} gyroscope samples before the first and {after} after' in n
               for n in rec.notes)


def test_duplicates_are_dropped_and_counted() -> None:
    t = T0 + np.array([0, 10, 10, 20, 30, 30, 30, 40]) * 1_000_000
    v = np.arange(24, dtype=np.float64).reshape(8, 3)
    s = stream('gyroscope', t, v)
    assert s.duplicates == 3
    np.testing.assert_array_equal(s.stamp_ns, np.unique(t))
    np.testing.assert_array_equal(s.values, v[[0, 1, 3, 4, 7]])
    rec = build_recording('generic', stream('accelerometer', t, linear(t)), s, 'x', [])
    assert any('dropped 3 gyroscope rows' in n for n in rec.notes)
    assert any('dropped 3 accelerometer rows' in n for n in rec.notes)


def test_backwards_time_is_refused_at_its_line() -> None:
    t = np.array([0.0, 0.01, 0.005])
    with pytest.raises(InputError) as info:
        make_stream('gyroscope', 'g.csv', t, (t * 1e9).astype(np.int64), np.zeros((3, 3)),
                    np.array([2, 3, 7]), 'Time (s)', 's')
    assert str(info.value).startswith('g.csv:7: ')
    assert '0.005 s after 0.01 s on line 3' in str(info.value)


def test_gap_is_noted() -> None:
    t = T0 + np.concatenate([np.arange(50), np.arange(100, 150)]) * 10_000_000
    rec = build_recording('generic', stream('accelerometer', t, linear(t)),
                          stream('gyroscope', t, np.zeros((t.size, 3))), 'x', [])
    assert any('gaps longer' in n and '510.0 ms' in n for n in rec.notes)


def test_accelerometer_hole_is_not_interpolated() -> None:
    tg = T0 + np.arange(1000) * 10_000_000                       # 10 s of gyro at 100 Hz
    ta = T0 + np.concatenate([np.arange(200), np.arange(700, 1000)]) * 10_000_000  # 2-7 s lost
    rec = build_recording('generic', stream('accelerometer', ta, linear(ta)),
                          stream('gyroscope', tg, np.zeros((tg.size, 3))), 'x', [])
    assert len(rec) == 500  # the 500 gyro samples strictly inside the hole are gone
    assert np.diff(rec.stamp_ns).max() == 5_010_000_000  # the hole stays a gap for max_dt
    assert any('dropped 500 gyroscope samples' in n for n in rec.notes)
    np.testing.assert_allclose(rec.accel, linear(rec.stamp_ns), atol=1e-9)


@settings(deadline=None, max_examples=60)
@given(acc_dt=st.lists(st.integers(0, 30_000_000), min_size=2, max_size=60),
       gyr_dt=st.lists(st.integers(0, 30_000_000), min_size=2, max_size=60),
       shift=st.integers(-200_000_000, 200_000_000))
def test_merge_property(acc_dt: list[int], gyr_dt: list[int], shift: int) -> None:
    acc_t = T0 + np.cumsum(acc_dt)
    gyr_t = T0 + shift + np.cumsum(gyr_dt)
    acc = stream('accelerometer', acc_t, linear(acc_t))
    gyr = stream('gyroscope', gyr_t, np.column_stack([gyr_t - T0] * 3).astype(np.float64))
    overlap = (gyr.stamp_ns >= acc.stamp_ns[0]) & (gyr.stamp_ns <= acc.stamp_ns[-1])
    if not overlap.any():
        with pytest.raises(InputError, match='do not overlap'):
            build_recording('generic', acc, gyr, 'x', [])
        return
    # Gyro stamps strictly inside a hole of the accelerometer (a step longer than GAP_FACTOR
    # median steps) are dropped rather than interpolated across.
    a = acc.stamp_ns
    steps = np.diff(a)
    limit = GAP_FACTOR * float(np.median(steps)) if steps.size >= 2 else float('inf')
    holes = [(int(a[k]), int(a[k + 1])) for k in range(steps.size) if steps[k] > limit]
    kept = [t for t in np.unique(gyr_t)[overlap].tolist()
            if not any(lo < t < hi for lo, hi in holes)]
    if not kept:
        return
    rec = build_recording('generic', acc, gyr, 'x', [])
    assert np.all(np.diff(rec.stamp_ns) > 0)
    np.testing.assert_array_equal(rec.stamp_ns, np.array(kept, dtype=np.int64))
    np.testing.assert_array_equal(rec.gyro[:, 0], (rec.stamp_ns - T0).astype(np.float64))
    np.testing.assert_allclose(rec.accel, linear(rec.stamp_ns), atol=1e-9)


@settings(deadline=None, max_examples=40)
@given(values=st.lists(st.tuples(*[st.floats(-50, 50, allow_nan=False)] * 6), min_size=2,
                       max_size=30),
       dialect=st.sampled_from([(',', False), ('\t', False), (';', False), ('\t', True),
                                (';', True)]),
       quote=st.booleans())
def test_phyphox_dialect_round_trip(values: list[tuple[float, ...]], dialect: tuple[str, bool],
                                    quote: bool) -> None:
    sep, dc = dialect
    arr = np.array(values, dtype=np.float64)

    def cell(v: float) -> str:
        s = repr(float(v))
        s = s.replace('.', ',') if dc else s
        return f'"{s}"' if quote else s

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'Raw Data.csv'
        head = ['Time (s)'] + [f'Acceleration {a} (m/s^2)' for a in 'xyz'] + \
            [f'Gyroscope {a} (rad/s)' for a in 'xyz']
        with open(path, 'w') as f:
            f.write(sep.join(f'"{h}"' for h in head) + '\n')
            for i, row in enumerate(arr):
                f.write(sep.join([cell(i * 0.01), *(cell(v) for v in row)]) + '\n')
        rec = read_recording([path], start_time_ns=0)
    np.testing.assert_array_equal(rec.accel, arr[:, :3])
    np.testing.assert_array_equal(rec.gyro, arr[:, 3:])
    assert rec.stamp_ns.tolist() == [int(round(i * 0.01 * 1e9)) for i in range(len(arr))]


@pytest.mark.parametrize('line,sep', [('"a","b","c"\n', ','), ('"a;x";"b";"c"\n', ';'),
                                      ('a\tb\tc\n', '\t'), ('"a,b"\t"c,d"\n', '\t'),
                                      ('single\n', ',')])
def test_sniff_separator(line: str, sep: str) -> None:
    assert sniff_separator(line) == sep
