"""
``csv2bag``'s streaming path equals the in-memory reading, sample for sample and note for note.

:func:`~imu_planar_odom.io.phone_csv.read_recording` with ``spools`` streams Sensor Logger and
phyphox exports a block at a time through temporary files
(:mod:`~imu_planar_odom.io.phone_csv.spooled_stream`,
:mod:`~imu_planar_odom.io.phone_csv.spooled_merge`); without, it reads them into memory, the
reference. Here both read the same exports, cut into small blocks and chunks so that every
carried row (a repeated stamp, time going backwards, an interpolation or a hole across a
chunk edge) falls on a boundary, and must give the same samples bit for bit and the same
facts. Bad input and files the fast parser declines fall back to the in-memory reading, which
names the file and line. The exact chunked median is checked against numpy's.
"""

from __future__ import annotations

import os
from pathlib import Path
import zipfile

from hypothesis import given, settings, strategies as st
from imu_planar_odom.io import spool as spool_module
from imu_planar_odom.io.bag_writer import write_imu_bag
from imu_planar_odom.io.chunked_median import chunked_median, chunked_median_above
from imu_planar_odom.io.errors import InputError, OutputError
from imu_planar_odom.io.phone_csv import fast_table, read_recording
from imu_planar_odom.io.phone_export import write_phone_export
from imu_planar_odom.io.recording import GapStats, ImuRecording, RecordingFacts
from imu_planar_odom.io.spool import (intervals, MERGED_ROW, Spool, SpoolArena,
                                      SpooledRecording)
import numpy as np
import pytest

START = 1_719_687_296_000_000_000

#: The accelerometer and gyroscope files of each app's export.
ACCEL_FILE = {'phyphox': 'Accelerometer.csv', 'sensorlogger': 'TotalAcceleration.csv'}
GYRO_FILE = {'phyphox': 'Gyroscope.csv', 'sensorlogger': 'Gyroscope.csv'}


@pytest.fixture(autouse=True)
def small_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Parse 4 KiB blocks and read spools 97 rows at a time: many boundaries per export."""
    monkeypatch.setattr(fast_table, 'BLOCK_BYTES', 4096)
    monkeypatch.setattr(spool_module, 'SPOOL_CHUNK_ROWS', 97)


def _export(folder: Path, fmt: str, seed: int, n: int = 1500, *,
            accel_ns: np.ndarray | None = None, gyro_ns: np.ndarray | None = None,
            scale: float = 1.0) -> Path:
    """Write a synthetic export with jittered clocks and return its folder."""
    rng = np.random.default_rng(seed)
    if accel_ns is None:
        accel_ns = START + 5_000_000 + np.cumsum(rng.integers(9_000_000, 11_000_000, n))
    if gyro_ns is None:
        gyro_ns = accel_ns + 2_000_000 + rng.integers(-500_000, 500_000, accel_ns.size)
        gyro_ns = np.maximum.accumulate(gyro_ns)
    accel = (rng.normal(0, 0.3, (accel_ns.size, 3)) + [0, 0, 9.81]) * scale
    gyro = rng.normal(0, 0.2, (gyro_ns.size, 3))
    write_phone_export(fmt, folder, START, accel_ns, accel, gyro_ns, gyro)
    return folder


def both(inputs: list[Path], tmp_path: Path) -> tuple[SpooledRecording, ImuRecording]:
    """Return the streamed and the in-memory reading of the same export."""
    spooled = read_recording(inputs, spools=SpoolArena(tmp_path))
    memory = read_recording(inputs)
    assert isinstance(spooled, SpooledRecording), 'the export was not streamed'
    assert isinstance(memory, ImuRecording)
    return spooled, memory


def assert_same(spooled: SpooledRecording, memory: ImuRecording) -> None:
    """Assert the same samples (bit for bit), facts and median interval."""
    assert len(spooled) == len(memory)
    stamps, accel, gyro = spooled.rows(0, len(spooled))
    assert stamps.tobytes() == memory.stamp_ns.tobytes()
    assert accel.tobytes() == memory.accel.tobytes()
    assert gyro.tobytes() == memory.gyro.tobytes()
    assert spooled.facts() == memory.facts()
    assert spooled.median_interval_ns() == memory.median_interval_ns()
    part = spooled.rows(7, 300)
    assert all(np.array_equal(a, b) for a, b in zip(part, memory.rows(7, 300)))


@pytest.mark.parametrize('fmt', ['phyphox', 'sensorlogger'])
@pytest.mark.parametrize('seed', [1, 2])
def test_streamed_export_equals_the_in_memory_reading(tmp_path: Path, fmt: str,
                                                      seed: int) -> None:
    """A plain export: the same samples and facts, chunk boundaries everywhere."""
    spooled, memory = both([_export(tmp_path / 'e', fmt, seed)], tmp_path)
    assert_same(spooled, memory)
    spooled.close()


@pytest.mark.parametrize('fmt', ['phyphox', 'sensorlogger'])
def test_holes_duplicates_and_the_overlap_across_chunks(tmp_path: Path, fmt: str) -> None:
    """Accelerometer holes, repeated stamps and gyroscope samples outside the overlap."""
    rng = np.random.default_rng(7)
    n = 2000
    accel_ns = START + 500_000_000 + np.cumsum(rng.integers(9_000_000, 11_000_000, n))
    for at in (96, 97, 98, 500, 1203):
        accel_ns[at:] += 400_000_000  # holes, some at the chunk edges (97 rows)
    gyro_ns = np.concatenate([accel_ns[0] - np.arange(30, 0, -1) * 10_000_000,
                              accel_ns + 3_000_000,
                              accel_ns[-1] + np.arange(1, 40) * 10_000_000])
    folder = _export(tmp_path / 'e', fmt, 3, accel_ns=accel_ns, gyro_ns=gyro_ns)
    for name, lo, hi in ((ACCEL_FILE[fmt], 200, 1000), (GYRO_FILE[fmt], 1000, 1400)):
        # Every row from lo to hi twice: parse blocks (4 KiB) end between a row and its repeat.
        lines = (folder / name).read_text().splitlines()
        lines = [row for i, row in enumerate(lines) for _ in range(2 if lo <= i < hi else 1)]
        (folder / name).write_text('\n'.join(lines) + '\n')
    spooled, memory = both([folder], tmp_path)
    assert_same(spooled, memory)
    notes = ' '.join(memory.notes)
    assert 'fall in gaps of the accelerometer' in notes and 'repeating the previous' in notes
    assert 'kept the overlap of both sensors: dropped 30' in notes
    assert memory.facts().gaps.count == 3  # the holes at rows 96-98 make one


def test_sensorlogger_accelerometer_plus_gravity_and_ios_flip(tmp_path: Path) -> None:
    """Accelerometer.csv + Gravity.csv (added chunk by chunk) of an iOS recording in g."""
    folder = _export(tmp_path / 'e', 'sensorlogger', 4, scale=1 / 9.80665)
    (folder / 'TotalAcceleration.csv').unlink()
    gravity = (folder / 'Gravity.csv').read_text().splitlines()
    (folder / 'Gravity.csv').write_text('\n'.join(gravity[:1] + gravity[3:-5]) + '\n')
    meta = (folder / 'Metadata.csv').read_text().splitlines()
    header, values = meta[0].split(','), meta[1].split(',')
    values[header.index('platform')] = 'ios'
    (folder / 'Metadata.csv').write_text(f'{meta[0]}\n{",".join(values)}\n')
    spooled, memory = both([folder], tmp_path)
    assert_same(spooled, memory)
    notes = ' '.join(memory.notes)
    assert 'accelerometer = ' in notes and 'sign-flipped' in notes and 'taken as g' in notes
    assert '2 samples outside the overlap' in notes or 'outside the overlap dropped' in notes


def test_phyphox_unit_only_headers_in_one_file_and_linear_only(tmp_path: Path) -> None:
    """Both sensors in one file, each with its own time column; a linear-only recording."""
    rng = np.random.default_rng(5)
    n = 900
    t = np.cumsum(rng.uniform(0.008, 0.012, n))
    tg = t + 0.003
    acc = rng.normal(0, 0.5, (n, 3))  # no gravity: the median norm decides 'linear'
    gyr = rng.normal(0, 0.2, (n, 3))
    rows = ['"Time (s)","X (m/s^2)","Y (m/s^2)","Z (m/s^2)","Time (s)","X (rad/s)",'
            '"Y (rad/s)","Z (rad/s)"']
    rows += [','.join(f'{v:.9E}' for v in (t[i], *acc[i], tg[i], *gyr[i])) for i in range(n)]
    folder = tmp_path / 'e'
    folder.mkdir()
    (folder / 'Raw Data.csv').write_text('\n'.join(rows))
    spooled, memory = both([folder], tmp_path)
    assert_same(spooled, memory)
    assert any('linear acceleration (no gravity)' in note for note in memory.notes)


def test_zipped_export_streams(tmp_path: Path) -> None:
    """A zip of the export is streamed member by member."""
    folder = _export(tmp_path / 'e', 'phyphox', 6)
    archive = tmp_path / 'export.zip'
    with zipfile.ZipFile(archive, 'w', zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(folder.rglob('*.csv')):
            zf.write(path, f'rec/{path.relative_to(folder)}')
    spooled, memory = both([archive], tmp_path)
    assert_same(spooled, memory)


@pytest.mark.parametrize('case', ['bad cell', 'backwards', 'no overlap'])
def test_bad_input_falls_back_and_names_the_line(tmp_path: Path, case: str) -> None:
    """Bad data read by the streaming path raises the in-memory reader's own error."""
    folder = _export(tmp_path / 'e', 'phyphox', 8)
    gyro = folder / 'Gyroscope.csv'
    lines = gyro.read_text().splitlines()
    if case == 'bad cell':
        lines[1200] = lines[1200].replace(',', ',abc', 1)
    elif case == 'backwards':
        lines[1100], lines[1101] = lines[1101], lines[1100]
    else:
        lines[1:] = [','.join([f'{float(r.split(",")[0]) + 1e5:.9E}'] + r.split(',')[1:])
                     for r in lines[1:]]
    gyro.write_text('\n'.join(lines))
    with pytest.raises(InputError) as memory:
        read_recording([folder])
    arena = SpoolArena(tmp_path)
    with pytest.raises(InputError) as spooled:
        read_recording([folder], spools=arena)
    assert str(spooled.value) == str(memory.value)
    assert all(s._file.closed for s in arena._spools) and not arena._spools


def test_time_going_back_at_any_block_edge_is_refused(tmp_path: Path) -> None:
    """Two rows swapped at each of 80 places in a row: one falls on every parse block edge."""
    folder = _export(tmp_path / 'e', 'sensorlogger', 12)
    gyro = folder / 'Gyroscope.csv'
    lines = gyro.read_text().splitlines()
    for i in range(1000, 1080):
        swapped = lines[:i] + [lines[i + 1], lines[i]] + lines[i + 2:]
        gyro.write_text('\n'.join(swapped) + '\n')
        arena = SpoolArena(tmp_path)
        with pytest.raises(InputError, match='time goes backwards'):
            read_recording([folder], spools=arena)
        assert not arena._spools


def test_a_file_the_fast_parser_declines_is_read_in_memory(tmp_path: Path) -> None:
    """A quoted cell deep in the file: the in-memory reading, and no spool left open."""
    folder = _export(tmp_path / 'e', 'sensorlogger', 9)
    gyro = folder / 'Gyroscope.csv'
    lines = gyro.read_text().splitlines()
    lines[1300] = ','.join(f'"{c}"' for c in lines[1300].split(','))
    gyro.write_text('\n'.join(lines) + '\n')
    arena = SpoolArena(tmp_path)
    got = read_recording([folder], spools=arena)
    memory = read_recording([folder])
    assert isinstance(got, ImuRecording)
    assert got.stamp_ns.tobytes() == memory.stamp_ns.tobytes()
    assert got.accel.tobytes() == memory.accel.tobytes()
    assert got.facts() == memory.facts()
    assert not arena._spools


def test_csv2bag_leaves_nothing_beside_the_bag(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """The spools are anonymous files beside the output, all closed when csv2bag returns."""
    from imu_planar_odom.cli.csv2bag import main
    opened: list[object] = []
    real = spool_module.tempfile.TemporaryFile

    def spy(**kw: object) -> object:
        f = real(**kw)
        opened.append((kw.get('dir'), f))
        return f
    monkeypatch.setattr(spool_module.tempfile, 'TemporaryFile', spy)
    folder = _export(tmp_path / 'e', 'phyphox', 10)
    out = tmp_path / 'out'
    out.mkdir()
    assert main([str(folder), '-o', str(out / 'bag'), '--quiet']) == 0
    assert os.listdir(out) == ['bag']
    # One spool per sensor and one for the merged samples.
    assert len(opened) == 3 and all(d == out and f.closed for d, f in opened)
    # An output in folders still to be made: the spools go to the nearest one that exists.
    opened.clear()
    assert main([str(folder), '-o', str(out / 'new' / 'sub' / 'bag'), '--quiet']) == 0
    assert sorted(os.listdir(out)) == ['bag', 'new'] and os.listdir(out / 'new' / 'sub') == ['bag']
    # One spool per sensor and one for the merged samples.
    assert len(opened) == 3 and all(d == out and f.closed for d, f in opened)


def _spooled_recording(tmp_path: Path, rec: ImuRecording) -> SpooledRecording:
    """Return ``rec`` copied onto a spool."""
    spool = Spool(MERGED_ROW, tmp_path)
    rows = np.empty(len(rec), dtype=MERGED_ROW)
    rows['t'], rows['a'], rows['g'] = rec.stamp_ns, rec.accel, rec.gyro
    spool.append(rows)
    facts = RecordingFacts(len(rec), int(rec.stamp_ns[0]), int(rec.stamp_ns[-1]),
                           GapStats(0, 0.0, 0, 0), rec.source_format, rec.time_base,
                           rec.sources, rec.notes)
    return SpooledRecording(spool, facts, rec.median_interval_ns())


@pytest.mark.parametrize('case', ['ok', 'accel', 'gyro', 'both', 'stamp'])
def test_writer_gives_a_spooled_recording_the_same_bag_and_errors(
        tmp_path: Path, case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """write_imu_bag writes the same bytes, or refuses with the same message, from disk."""
    from imu_planar_odom.io import bag_writer
    monkeypatch.setattr(bag_writer, 'CHECK_ROWS', 50)
    rng = np.random.default_rng(11)
    n = 400
    stamp = START + np.cumsum(rng.integers(9_000_000, 11_000_000, n))
    accel = rng.normal(0, 0.3, (n, 3)) + [0, 0, 9.81]
    gyro = rng.normal(0, 0.2, (n, 3))
    if case in ('accel', 'both'):
        accel[[230, 260], 1] = np.nan
    if case in ('gyro', 'both'):
        gyro[[120, 330], 2] = np.inf
    if case == 'stamp':
        stamp[310] = 2**62
    rec = ImuRecording(stamp, accel, gyro, 'generic', 'test clock', ('a.csv',))
    spooled = _spooled_recording(tmp_path, rec)
    if case != 'ok':
        with pytest.raises(OutputError) as memory:
            write_imu_bag(tmp_path / 'a', rec)
        with pytest.raises(OutputError) as disk:
            write_imu_bag(tmp_path / 'b', spooled)
        assert str(disk.value) == str(memory.value)
        return
    a = write_imu_bag(tmp_path / 'a', rec)
    b = write_imu_bag(tmp_path / 'b', spooled)
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'a') as ra, Reader(tmp_path / 'b') as rb:
        assert [(t, bytes(m)) for _, t, m in ra.messages()] == \
            [(t, bytes(m)) for _, t, m in rb.messages()]
    assert (a.first_stamp_ns, a.last_stamp_ns) == (b.first_stamp_ns, b.last_stamp_ns)
    assert np.array_equal(a.accel_cov, b.accel_cov) and np.array_equal(a.gyro_cov, b.gyro_cov)


def test_spool_round_trip_and_close(tmp_path: Path) -> None:
    """Rows come back as written, in ranges and chunks; closing removes the file."""
    with Spool(np.int64, tmp_path) as spool:
        for part in np.array_split(np.arange(1000, dtype=np.int64) * 3, 7):
            spool.append(part)
        assert len(spool) == 1000 and os.listdir(tmp_path) == []
        assert np.array_equal(spool.read(995, 2000), np.arange(995, 1000) * 3)
        assert spool.read(10, 5).size == 0
        assert np.array_equal(np.concatenate(list(spool.chunks(64))), np.arange(1000) * 3)
    assert spool._file.closed
    stamps = np.cumsum(np.arange(1, 40, dtype=np.int64) ** 2)
    for size in (1, 2, 5, 39, 50):
        parts = list(intervals(stamps[i:i + size] for i in range(0, stamps.size, size)))
        assert np.array_equal(np.concatenate([a for a, _ in parts]), stamps[:-1])
        assert np.array_equal(np.concatenate([d for _, d in parts]), np.diff(stamps))
        assert all(d.size for _, d in parts)  # no empty chunk: its max is undefined
    with pytest.raises(ValueError):
        Spool(np.int64, tmp_path).append(np.zeros((2, 2), dtype=np.int64))


_INTS = st.lists(st.integers(-2**63, 2**63 - 1), min_size=1, max_size=300)
_FLOATS = st.lists(st.floats(allow_nan=False, allow_infinity=True, width=64), min_size=1,
                   max_size=300)


@settings(deadline=None, max_examples=150)
@given(values=st.one_of(_INTS, _FLOATS), chunk=st.integers(1, 50))
def test_chunked_median_is_numpys(values: list, chunk: int) -> None:
    """The median over chunks is numpy's, bit for bit (sign of zero aside)."""
    arr = np.array(values, dtype=np.int64 if isinstance(values[0], int) else np.float64)
    with np.errstate(invalid='ignore', over='ignore'):
        want = float(np.median(arr))
    got = chunked_median(lambda: (arr[i:i + chunk] for i in range(0, arr.size, chunk)))
    assert got == want or (np.isnan(got) and np.isnan(want))


@settings(deadline=None, max_examples=300)
@given(picks=st.lists(st.integers(0, 5), min_size=1, max_size=40), chunk=st.integers(1, 9),
       threshold=st.sampled_from([4.9, 0.0, 1.0, 1e-300]))
def test_chunked_median_above_is_numpys_comparison(picks: list[int], chunk: int,
                                                   threshold: float) -> None:
    """The one-pass threshold test agrees with np.median(values) > threshold, at the edges."""
    near = np.array([threshold, np.nextafter(threshold, np.inf), np.nextafter(threshold, -np.inf),
                     threshold + 1.0, threshold - 1.0,
                     np.nextafter(np.nextafter(threshold, np.inf), np.inf)])
    arr = near[picks]
    got = chunked_median_above(lambda: (arr[i:i + chunk] for i in range(0, arr.size, chunk)),
                               threshold)
    assert got == bool(np.median(arr) > threshold)


@pytest.mark.realdata
@pytest.mark.skipif(not os.environ.get('IMU_PLANAR_ODOM_REAL_DATA'),
                    reason='IMU_PLANAR_ODOM_REAL_DATA is not set')
@pytest.mark.parametrize('name', ['sensorlogger_fullyaw', 'phyphox_table_line_auschev',
                                  'phyphox_turntable_gyro', 'sensorlogger_table_igor/rec_bom'])
def test_real_exports_stream_like_in_memory(tmp_path: Path, name: str,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """The real Sensor Logger and phyphox recordings: streamed as read in memory."""
    monkeypatch.setattr(fast_table, 'BLOCK_BYTES', 1 << 16)
    monkeypatch.setattr(spool_module, 'SPOOL_CHUNK_ROWS', 5000)
    folder = Path(os.environ['IMU_PLANAR_ODOM_REAL_DATA']) / name
    if not folder.exists():
        pytest.skip(f'{name} is missing')
    try:
        memory = read_recording([folder])
    except InputError as err:
        with pytest.raises(InputError) as spooled_err:
            read_recording([folder], spools=SpoolArena(tmp_path))
        assert str(spooled_err.value) == str(err)
        return
    spooled = read_recording([folder], spools=SpoolArena(tmp_path))
    if isinstance(spooled, ImuRecording):
        pytest.fail(f'{name} was not streamed')
    assert_same(spooled, memory)


def test_a_gyroscope_dropout_does_not_pull_the_accelerometer_into_memory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """200 s without gyroscope samples: the merge window holds one spool chunk at most."""
    from imu_planar_odom.io.phone_csv import spooled_merge
    held: list[int] = []
    real = spooled_merge._Window.cover

    def spy(self: object, lo: int) -> tuple[np.ndarray, np.ndarray]:
        t, v = real(self, lo)
        held.append(t.size)
        return t, v
    monkeypatch.setattr(spooled_merge._Window, 'cover', spy)
    n = 20000
    accel_ns = START + 10_000_000 + np.arange(n) * 10_000_000
    gyro_ns = np.concatenate([accel_ns[:10] + 1, accel_ns[-10:] - 1])
    folder = _export(tmp_path / 'e', 'sensorlogger', 13, accel_ns=accel_ns, gyro_ns=gyro_ns)
    spooled, memory = both([folder], tmp_path)
    assert_same(spooled, memory)
    assert len(memory) == 20 and max(held) <= 97 + 1


def test_spools_that_cannot_be_written_fall_back_to_memory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A folder where no temporary file can be written: the in-memory reading, the same."""
    folder = _export(tmp_path / 'e', 'phyphox', 14)

    def refuse(*args: object, **kw: object) -> object:
        raise PermissionError(13, 'Permission denied', str(tmp_path))
    monkeypatch.setattr(spool_module.tempfile, 'TemporaryFile', refuse)
    arena = SpoolArena(tmp_path)
    got = read_recording([folder], spools=arena)
    memory = read_recording([folder])
    assert isinstance(got, ImuRecording) and got.facts() == memory.facts()
    assert got.accel.tobytes() == memory.accel.tobytes() and not arena._spools
