"""The numpy CSV cells equal Python's formatting, value for value."""

from __future__ import annotations

from pathlib import Path

from hypothesis import given, settings, strategies as st
from imu_planar_odom.io.csv_text import fixed_cells, int_cells, join_rows, stamp_cells
from imu_planar_odom.io.trajectory_csv import (CHUNK_ROWS, HEADER, pose_rows_python,
                                               TRACK_HEADER, write_pose_csv)
import numpy as np
import pytest


def text(cells: np.ndarray) -> list[str]:
    """Return the cells as strings (padding dropped)."""
    return join_rows([cells]).decode('ascii').splitlines()


AWKWARD = [0.0, -0.0, 1e-12, -1e-12, 0.5, -0.5, 0.0009765625, -0.0009765625, 1.5e-9, 2.5e-9,
           0.9999999995, 0.99999999949999, 999999.9999999999, -999999.9999999999, 1e6, -1e6,
           1e300, -1e300, 5e-324, float('nan'), float('inf'), float('-inf'), 123456.789,
           2.0 ** -30, 3 * 2.0 ** -31, 1 / 3, -2 / 3, 0.1, 0.2, 0.3, 4.35, 4.345, 1e-9, 5e-10]


@pytest.mark.parametrize('decimals', [1, 3, 6, 9])
def test_awkward_values_format_as_python(decimals: int) -> None:
    values = np.array(AWKWARD)
    assert text(fixed_cells(values, decimals)) == [format(v, f'.{decimals}f') for v in AWKWARD]


def test_random_values_of_every_scale_format_as_python() -> None:
    rng = np.random.default_rng(7)
    values = np.concatenate([
        rng.normal(0, 1, 20000), rng.normal(0, 1e3, 20000), rng.uniform(-1e6, 1e6, 20000),
        rng.normal(0, 1e-6, 20000), np.round(rng.normal(0, 10, 20000), 9),
        np.round(rng.normal(0, 10, 20000), 10) + 5e-10, rng.integers(-2**20, 2**20, 20000)
        * 2.0 ** -rng.integers(0, 40, 20000)])
    assert text(fixed_cells(values, 9)) == [f'{v:.9f}' for v in values.tolist()]


@settings(deadline=None, max_examples=300)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=30))
def test_any_floats_format_as_python(values: list[float]) -> None:
    assert text(fixed_cells(np.array(values), 9)) == [f'{v:.9f}' for v in values]


def test_ints_and_stamps_format_as_python() -> None:
    ints = np.array([0, 1, -1, 9, 10, -10, 99, 2**62, -2**62, 123456789012345678])
    assert text(int_cells(ints)) == [str(v) for v in ints.tolist()]
    stamps = np.array([0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_010_000_000, -1,
                       -1_500_000_000, 2**62], dtype=np.int64)
    assert text(stamp_cells(stamps)) == [f'{s}.{n:09d}' for s, n in
                                         (divmod(int(t), 10**9) for t in stamps)]


def test_rows_join_columns_with_commas() -> None:
    a = fixed_cells(np.array([1.25, -300.5]), 2)
    b = int_cells(np.array([7, 12345]))
    assert join_rows([a, b]) == b'1.25,7\n-300.50,12345\n'
    with pytest.raises(ValueError, match='decimals'):
        fixed_cells(np.zeros(1), 12)


def test_a_track_file_equals_the_python_rows(tmp_path: Path) -> None:
    """write_pose_csv (numpy, in chunks) writes what the old row-by-row formatting wrote."""
    rng = np.random.default_rng(11)
    n = CHUNK_ROWS + 1234
    t = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(1, 20_000_000, n))
    cols = [np.cumsum(rng.normal(0, 0.01, n)) for _ in range(5)]
    cols[2][::97] = -0.0
    held = rng.random(n) < 0.3
    out = tmp_path / 'traj.csv'
    write_pose_csv(out, t, *cols, stationary=held)
    assert out.read_bytes() == (TRACK_HEADER + '\n').encode() + pose_rows_python(t, cols, held)
    write_pose_csv(out, t[:5], *(c[:5] for c in cols), force=True)
    assert out.read_bytes() == (HEADER + '\n').encode() + pose_rows_python(t[:5], [
        c[:5] for c in cols], None)
