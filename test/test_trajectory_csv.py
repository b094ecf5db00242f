"""The trajectory CSV: its bytes, chunked writing, staging, refusals and reading back."""

from __future__ import annotations

import os
from pathlib import Path

from imu_planar_odom.io import trajectory_csv
from imu_planar_odom.io.errors import OutputError
from imu_planar_odom.io.trajectory_csv import (CHUNK_ROWS, read_trajectory_csv, TRACK_HEADER,
                                               write_pose_csv)
import numpy as np
import pytest


def test_the_bytes_of_a_few_rows(tmp_path: Path) -> None:
    """Stamps exact to the ns; nine decimals, correctly rounded, -0.0 signed; 0/1 flags."""
    out = tmp_path / 'traj.csv'
    stamps = np.array([0, 1, 1_700_000_000_010_000_000, 2**62], dtype=np.int64)
    x = [0.0, -0.0, 1.25, -300.5]
    y = [0.1, -2 / 3, 1e-12, -1e-12]
    yaw = [0.0009765625, -0.0009765625, 123456.789, 1e6]  # 2**-10: a tie, to even
    v = [0.9999999995, 0.99999999949999, 1e-9, 4.345]  # the first is stored below the tie
    d = [1 / 3, 2.0 ** -30, 999999.9999999999, 12.0]
    write_pose_csv(out, stamps, x, y, yaw, v, d, stationary=np.array([True, False, 1, 0]))
    assert out.read_text() == (
        't,x,y,yaw,v,d,stationary\n'
        '0.000000000,0.000000000,0.100000000,0.000976562,0.999999999,0.333333333,1\n'
        '0.000000001,-0.000000000,-0.666666667,-0.000976562,0.999999999,0.000000001,0\n'
        '1700000000.010000000,1.250000000,0.000000000,123456.789000000,0.000000001,'
        '1000000.000000000,1\n'
        '4611686018.427387904,-300.500000000,-0.000000000,1000000.000000000,4.345000000,'
        '12.000000000,0\n')
    write_pose_csv(out, stamps[:1], *([c[0]] for c in (x, y, yaw, v, d)), force=True)
    assert out.read_text() == ('t,x,y,yaw,v,d\n0.000000000,0.000000000,0.100000000,'
                               '0.000976562,0.999999999,0.333333333\n')


def test_a_file_of_several_chunks_reads_back(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    n = CHUNK_ROWS + 1234
    t = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(1, 20_000_000, n))
    cols = [np.cumsum(rng.normal(0, 0.01, n)) for _ in range(5)]
    held = rng.random(n) < 0.3
    out = tmp_path / 'sub' / 'dir' / 'traj.csv'
    smoothed = (cols[0] + 0.25, cols[1] - 0.5)
    write_pose_csv(out, t, *cols, stationary=held, smoothed=smoothed)
    lines = out.read_text().splitlines()
    assert lines[0] == TRACK_HEADER and len(lines) == n + 1
    back = read_trajectory_csv(out)
    assert np.array_equal(back['t'], t)
    for name, col in zip(('x', 'y', 'yaw', 'v', 'd'), cols):
        np.testing.assert_allclose(back[name], col, rtol=0, atol=5e-10)
    assert np.array_equal(back['stationary'], held.astype(np.float64))
    np.testing.assert_allclose(back['x_smoothed'], smoothed[0], rtol=0, atol=5e-10)
    np.testing.assert_allclose(back['y_smoothed'], smoothed[1], rtol=0, atol=5e-10)
    assert sorted(p.name for p in out.parent.iterdir()) == ['traj.csv']


def test_existing_output_refused_then_replaced(tmp_path: Path) -> None:
    out = tmp_path / 'traj.csv'
    out.write_text('old\n')
    one = np.zeros(1)
    with pytest.raises(OutputError, match='already exists; pass --force'):
        write_pose_csv(out, np.array([5]), one, one, one, one, one)
    assert out.read_text() == 'old\n'
    write_pose_csv(out, np.array([5]), one, one, one, one, one, force=True)
    assert out.read_text().splitlines()[1].startswith('0.000000005,')


def test_a_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An error in the second chunk: no file, no staging folder; an older file stays."""
    real = trajectory_csv.pose_rows
    calls: list[int] = []

    def fail_second(*args: object) -> bytes:
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, 'No space left on device')
        return real(*args)
    monkeypatch.setattr(trajectory_csv, 'pose_rows', fail_second)
    n = CHUNK_ROWS + 5
    cols = [np.zeros(n)] * 5
    out = tmp_path / 'new' / 'traj.csv'
    with pytest.raises(OutputError, match=r'traj.csv: cannot write: .*No space left'):
        write_pose_csv(out, np.arange(n), *cols)
    assert list(tmp_path.iterdir()) == []  # the folder made for it is gone too
    kept = tmp_path / 'kept.csv'
    kept.write_text('old\n')
    calls.clear()
    with pytest.raises(OutputError):
        write_pose_csv(kept, np.arange(n), *cols, force=True)
    assert kept.read_text() == 'old\n' and [p.name for p in tmp_path.iterdir()] == ['kept.csv']


def test_ordinary_permissions_and_unwritable_places(tmp_path: Path) -> None:
    one = np.zeros(1)
    old = os.umask(0o027)
    try:
        write_pose_csv(tmp_path / 'a.csv', np.array([1]), one, one, one, one, one)
    finally:
        os.umask(old)
    assert (tmp_path / 'a.csv').stat().st_mode & 0o777 == 0o640
    (tmp_path / 'file').write_text('')
    with pytest.raises(OutputError, match='file/traj.csv: cannot write'):
        write_pose_csv(tmp_path / 'file' / 'traj.csv', np.array([1]), one, one, one, one, one)
