"""
The bad-input matrix of ``csv2bag`` and ``track`` (docs/operations.md), each case end to end.

Every case ends in a valid output (a bag that passes :func:`check_imu_bag`, or a trajectory
CSV), or in exit code 2 with exactly one ``error:`` line on stderr that names the file (and the
line, ``file:LINE:``, where there is one), no traceback, and nothing at the output path nor any
staging leftover beside it. Both tools run where the case applies to both (``track`` reads phone
exports through the same readers, and bags). The exports are written in ``tmp_path`` by
:func:`imu_planar_odom.io.phone_export.write_phone_export`, then damaged as each case says.

Rows tested at the reader level elsewhere are run here through the tools; the reader tests are
named in the docstrings. The last section holds the regression tests of the bugs this matrix
found (tracebacks, wrong messages) in :mod:`imu_planar_odom.io`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import io
import os
from pathlib import Path
import random
import shutil
import tempfile
import warnings
import zipfile

from imu_planar_odom.cli.csv2bag import main as csv2bag_main
from imu_planar_odom.cli.track import main as track_main
from imu_planar_odom.io.bag_reader import read_imu_bag
from imu_planar_odom.io.bag_writer import TYPESTORE, write_imu_bag, write_odometry_bag
from imu_planar_odom.io.errors import BagError
from imu_planar_odom.io.phone_csv import read_recording
from imu_planar_odom.io.phone_export import write_phone_export
from imu_planar_odom.io.recording import ImuRecording
from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
from mcap_decode import read_ros2_messages
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
import yaml

IMU_TYPE = 'sensor_msgs/msg/Imu'
T0_NS = 1_700_000_000_000_000_000  # 2023-11-14T22:13:20Z
N = 300  # samples per sensor: 3 s at 100 Hz, still for 1.5 s (track's 1 s rest), then a push


# --- exports, runs and the checks of their outcome ---------------------------------------------

def write_export(fmt: str, folder: Path, n: int = N) -> Path:
    """
    Write a phyphox or Sensor Logger export folder of a phone at rest, then pushed along y.

    :param fmt: ``'phyphox'`` or ``'sensorlogger'``.
    :param folder: the folder to create.
    :param n: samples per sensor, 100 Hz; the gyroscope 2 ms after the accelerometer.
    :returns: the folder.
    """
    rng = np.random.default_rng(1)
    accel_ns = T0_NS + 5_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    accel = rng.normal(0.0, 0.01, (n, 3)) + np.array([0.0, 0.0, 9.81])
    accel[n // 2:, 1] += 0.2
    gyro = rng.normal(0.0, 0.001, (n, 3))
    return write_phone_export(fmt, folder, T0_NS, accel_ns, accel, accel_ns + 2_000_000,
                              gyro).folder


def edit_lines(path: Path, change: Callable[[list[str]], object]) -> None:
    """Apply ``change(lines)`` to the lines of a text file, in place, keeping their endings."""
    with open(path, encoding='utf-8', newline='') as f:
        lines = f.read().splitlines(keepends=True)
    change(lines)
    with open(path, 'w', encoding='utf-8', newline='') as f:
        f.write(''.join(lines))


def set_cell(path: Path, line: int, column: int, text: str) -> None:
    """Replace cell ``column`` (0-based) of 1-based ``line`` of a comma-separated file."""
    def change(lines: list[str]) -> None:
        row = lines[line - 1].rstrip('\r\n')
        cells = row.split(',')
        cells[column] = text
        lines[line - 1] = ','.join(cells) + lines[line - 1][len(row):]
    edit_lines(path, change)


@dataclass(frozen=True)
class Run:
    """
    One run of a tool.

    :param code: the exit code ``main`` returned.
    :param out: what it printed on stdout.
    :param err: what it printed on stderr.
    :param output: the output path it was given (a bag directory or a trajectory CSV), alone
        in a fresh folder.
    """

    code: int
    out: str
    err: str
    output: Path


def run_tool(tool: str, inputs: Sequence[Path | str], tmp_path: Path,
             capsys: pytest.CaptureFixture[str], *args: str, quiet: bool = True) -> Run:
    """
    Run ``csv2bag`` or ``track`` through its ``main`` into a fresh output folder.

    A RuntimeWarning (numpy overflow and the like, which would print on stderr) is an error.

    :param tool: ``'csv2bag'`` or ``'track'``.
    :param inputs: the input paths.
    :param tmp_path: where the fresh output folder is made.
    :param capsys: pytest's capture of stdout and stderr.
    :param args: further arguments.
    :param quiet: pass ``--quiet``.
    """
    folder = Path(tempfile.mkdtemp(prefix=f'{tool}-', dir=tmp_path))
    output = folder / ('bag' if tool == 'csv2bag' else 'traj.csv')
    main = csv2bag_main if tool == 'csv2bag' else track_main
    argv = [*(str(p) for p in inputs), '-o', str(output), *args] + (['--quiet'] if quiet else [])
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)
        code = main(argv)
    captured = capsys.readouterr()
    return Run(code, captured.out, captured.err, output)


def csv2bag(inputs: Sequence[Path | str], tmp_path: Path, capsys: pytest.CaptureFixture[str],
            *args: str, quiet: bool = True) -> Run:
    """Run ``csv2bag`` (see :func:`run_tool`)."""
    return run_tool('csv2bag', inputs, tmp_path, capsys, *args, quiet=quiet)


def track(inputs: Sequence[Path | str], tmp_path: Path, capsys: pytest.CaptureFixture[str],
          *args: str) -> Run:
    """Run ``track`` (see :func:`run_tool`)."""
    return run_tool('track', inputs, tmp_path, capsys, *args)


def assert_refused(run: Run, path: Path | str, line: int | None = None,
                   contains: Sequence[str] = ()) -> str:
    """
    Assert a clean refusal: exit 2, one ``error: PATH[:LINE]: ...`` line, nothing written.

    :param run: the run.
    :param path: the file the message must start with.
    :param line: the line it must name, or None for none.
    :param contains: texts the message must hold.
    :returns: the error line.
    """
    assert run.code == 2, (run.code, run.err)
    assert 'Traceback' not in run.err
    lines = run.err.splitlines()
    assert len(lines) == 1, run.err
    where = f'{path}:{line}: ' if line is not None else f'{path}: '
    assert lines[0].startswith(f'error: {where}'), (where, lines[0])
    for text in contains:
        assert text in lines[0], (text, lines[0])
    assert len(lines[0]) < 2000, lines[0]
    assert list(run.output.parent.iterdir()) == [], 'output or staging left behind'
    return lines[0]


def assert_ok(run: Run) -> Run:
    """Assert exit 0, a valid output alone in its folder and nothing on stderr."""
    assert run.code == 0, run.err
    assert run.err == ''
    assert [p.name for p in run.output.parent.iterdir()] == [run.output.name]
    if run.output.suffix == '.csv':
        traj = read_trajectory_csv(run.output)
        assert traj['t'].size > 0 and (np.diff(traj['t']) > 0).all()
        assert all(np.isfinite(traj[k]).all() for k in ('x', 'y', 'yaw', 'v', 'd'))
    else:
        check_imu_bag(run.output)
    return run


def check_imu_bag(bag: Path) -> int:
    """
    Assert ``bag`` is a bag as ``csv2bag`` promises it; return its message count.

    These are the checks of the bag tests (test_bag_io.py, test_real_data_pipeline.py): the
    metadata.yaml is rosbag2 version 9 with MCAP storage, one file and one ``/imu`` topic of
    ``sensor_msgs/msg/Imu`` whose count matches the messages; read back with the independent
    reader (mcap_decode), every message is on ``/imu``, frame ``imu_link``, log time = header
    stamp, stamps strictly increasing, every value finite, no orientation (all zeros,
    ``orientation_covariance`` = [-1, 0, ...]), and the same finite symmetric 3x3 covariances
    with variances >= 0 in every message; :func:`read_imu_bag` reads the same stamps.
    """
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    (mcap,) = meta['relative_file_paths']
    assert sorted(p.name for p in bag.iterdir()) == sorted(['metadata.yaml', mcap])
    (topic,) = meta['topics_with_message_count']
    assert topic['topic_metadata']['name'] == '/imu'
    assert topic['topic_metadata']['type'] == IMU_TYPE
    msgs = read_ros2_messages(bag / mcap)
    assert len(msgs) == topic['message_count'] == meta['message_count'] > 0
    first = msgs[0].ros_msg
    acov = list(first.linear_acceleration_covariance)
    gcov = list(first.angular_velocity_covariance)
    for cov in (acov, gcov):
        c = np.array(cov).reshape(3, 3)
        assert np.isfinite(c).all() and (np.diag(c) >= 0).all() and np.array_equal(c, c.T)
    stamps = []
    for m in msgs:
        assert m.channel.topic == '/imu' and m.schema.name == IMU_TYPE
        msg = m.ros_msg
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert m.log_time_ns == stamp
        stamps.append(stamp)
        assert msg.header.frame_id == 'imu_link'
        a, g, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
        assert np.isfinite([a.x, a.y, a.z, g.x, g.y, g.z]).all()
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 0.0)
        assert list(msg.orientation_covariance) == [-1.0] + [0.0] * 8
        assert list(msg.linear_acceleration_covariance) == acov
        assert list(msg.angular_velocity_covariance) == gcov
    assert (np.diff(stamps) > 0).all()
    np.testing.assert_array_equal(read_imu_bag(bag).recording.stamp_ns, stamps)
    return len(msgs)


def assert_same_bag(a: Path, b: Path) -> None:
    """Assert two bags hold the same samples and covariances."""
    ra, rb = read_imu_bag(a), read_imu_bag(b)
    np.testing.assert_array_equal(ra.recording.stamp_ns, rb.recording.stamp_ns)
    np.testing.assert_array_equal(ra.recording.accel, rb.recording.accel)
    np.testing.assert_array_equal(ra.recording.gyro, rb.recording.gyro)
    np.testing.assert_array_equal(ra.covariances.accel, rb.covariances.accel)
    np.testing.assert_array_equal(ra.covariances.gyro, rb.covariances.gyro)


def assert_read_like(variant: Path, original: Path, tmp_path: Path,
                     capsys: pytest.CaptureFixture[str]) -> None:
    """Assert both tools read ``variant`` exactly as ``original`` (same bag, same track)."""
    bag = assert_ok(csv2bag([variant], tmp_path, capsys))
    assert_same_bag(bag.output, assert_ok(csv2bag([original], tmp_path, capsys)).output)
    traj = assert_ok(track([variant], tmp_path, capsys))
    ref = assert_ok(track([original], tmp_path, capsys))
    assert traj.output.read_bytes() == ref.output.read_bytes()


def both_refuse(inputs: Sequence[Path | str], tmp_path: Path, capsys: pytest.CaptureFixture[str],
                path: Path | str, line: int | None = None, contains: Sequence[str] = ()) -> str:
    """Assert ``csv2bag`` and ``track`` both refuse ``inputs`` with the same error line."""
    first = assert_refused(csv2bag(inputs, tmp_path, capsys), path, line, contains)
    assert assert_refused(track(inputs, tmp_path, capsys), path, line, contains) == first
    return first


@pytest.fixture
def phyphox(tmp_path: Path) -> Path:
    """Return a fresh phyphox export folder."""
    return write_export('phyphox', tmp_path / 'phyphox')


@pytest.fixture
def sensorlogger(tmp_path: Path) -> Path:
    """Return a fresh Sensor Logger export folder."""
    return write_export('sensorlogger', tmp_path / 'sensorlogger')


def copy_export(folder: Path, name: str) -> Path:
    """Return a copy of an export folder beside it."""
    return Path(shutil.copytree(folder, folder.parent / name))


# --- the matrix: phone exports ---------------------------------------------------------------

def test_truncated_files(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:
    """
    A cut last line is dropped with a note; a file cut in its header or to nothing is refused.

    A file cut short in its last line: that line is dropped with a note (phyphox: when it lacks
    cells, since phyphox ends its last line without a line break; Sensor Logger, which ends
    every line with one: whenever the break is missing, as the cut may fall inside a number).
    Cut inside its header: not recognised, so the sensor is missing and the message lists it
    among the files not recognised. Cut to nothing: ``file:1: empty file`` (reader test:
    test_phone_csv_errors.py::test_empty_file). A short row that is not a cut last line stays
    refused (test_missing_values).
    """
    for folder, ncells in ((phyphox, 'it has 3 of 4 cells and no line break'),
                           (sensorlogger, 'it has no line break')):
        gyro = folder / 'Gyroscope.csv'
        text = gyro.read_bytes()
        gyro.write_bytes(text[:-20])
        run = assert_ok(csv2bag([folder], tmp_path, capsys, quiet=False))
        assert f'dropped the last line ({N + 1}) of {gyro}: {ncells}' in ' '.join(run.out.split())
        assert_ok(track([folder], tmp_path, capsys))
        gyro.write_bytes(text[:12])
        both_refuse([folder], tmp_path, capsys, folder / 'Accelerometer.csv', None,
                    ['no gyroscope', 'files not recognised (ignored)', str(gyro)])
        gyro.write_bytes(b'')
        both_refuse([folder], tmp_path, capsys, gyro, 1, ['empty file'])


def test_truncated_or_corrupted_zip(phyphox: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A zip cut short: not a readable zip; a member with damaged data: that member, named."""
    archive = tmp_path / 'export.zip'
    with zipfile.ZipFile(archive, 'w', zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(phyphox.rglob('*.csv')):
            zf.write(f, f.relative_to(phyphox).as_posix())
    whole = archive.read_bytes()
    assert_ok(csv2bag([archive], tmp_path, capsys))
    archive.write_bytes(whole[:len(whole) // 2])
    both_refuse([archive], tmp_path, capsys, archive, None, ['not a readable zip file'])
    with zipfile.ZipFile(io.BytesIO(whole)) as zf:
        info = zf.getinfo('Gyroscope.csv')
    at = info.header_offset + 30 + len(info.filename) + info.compress_size // 2
    damaged = bytearray(whole)
    damaged[at:at + 8] = bytes(b ^ 0xA5 for b in damaged[at:at + 8])
    archive.write_bytes(bytes(damaged))
    both_refuse([archive], tmp_path, capsys, f'{archive}/Gyroscope.csv', None,
                ['corrupted zip member'])


def test_binary_garbage(sensorlogger: Path, tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:
    """
    Bytes that are not UTF-8 text: refused at the first line that does not decode.

    Random bytes as a CSV, or one bad byte in line 215, give ``file:LINE: not UTF-8 text``
    (reader test: test_phone_csv_errors.py::test_not_utf8); NUL bytes in a cell are text, so
    that cell is ``file:LINE: non-numeric cell``; random bytes named ``.zip``: not a readable
    zip.
    """
    rng = random.Random(5)
    garbage = bytes(rng.randrange(128, 256) for _ in range(4000))
    gyro = sensorlogger / 'Gyroscope.csv'
    text = gyro.read_bytes()
    gyro.write_bytes(garbage)
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 1, ['not UTF-8 text'])
    lines = text.splitlines(keepends=True)
    lines[214] = lines[214][:10] + b'\xff\xfe' + lines[214][10:]
    gyro.write_bytes(b''.join(lines))
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 215, ['not UTF-8 text', '0xff'])
    lines = text.splitlines(keepends=True)
    lines[10] = b'\x00\x00' + lines[10]
    gyro.write_bytes(b''.join(lines))
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 11,
                ["non-numeric cell '\\x00\\x00", "column 'time'"])
    lone = tmp_path / 'data.csv'
    lone.write_bytes(garbage)
    both_refuse([lone], tmp_path, capsys, lone, 1, ['not UTF-8 text'])
    fake_zip = tmp_path / 'export.zip'
    fake_zip.write_bytes(garbage)
    both_refuse([fake_zip], tmp_path, capsys, fake_zip, None, ['not a readable zip file'])


def test_bom_is_read_as_if_absent(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    """
    A UTF-8 byte-order mark on every file: read as if absent, same bag and same track.

    Reader test: test_phone_csv_errors.py::test_bom_is_ignored (phyphox, one file).
    """
    for folder in (phyphox, sensorlogger):
        bom = copy_export(folder, f'{folder.name}_bom')
        for f in bom.rglob('*.csv'):
            f.write_bytes(b'\xef\xbb\xbf' + f.read_bytes())
        assert_read_like(bom, folder, tmp_path, capsys)


def test_crlf_and_cr_line_ends_read_like_lf(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """
    CRLF (Windows) or CR-only line ends: read like LF, and errors name the right line.

    Reader test of the line numbers: test_phone_csv_errors.py::
    test_line_numbers_survive_quoted_newlines_blank_lines_and_crlf (generic format).
    """
    for folder in (phyphox, sensorlogger):
        for name, end in (('crlf', b'\r\n'), ('cr', b'\r')):
            variant = copy_export(folder, f'{folder.name}_{name}')
            for f in variant.rglob('*.csv'):
                f.write_bytes(f.read_bytes().replace(b'\n', end))
            assert_read_like(variant, folder, tmp_path, capsys)
    crlf = tmp_path / 'sensorlogger_crlf'
    set_cell(crlf / 'Gyroscope.csv', 77, 3, 'oops')
    both_refuse([crlf], tmp_path, capsys, crlf / 'Gyroscope.csv', 77, ["'oops'", "column 'y'"])


def test_very_long_lines(sensorlogger: Path, tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:
    """
    Very long lines: read when they are cells of a column, refused at their line otherwise.

    A 100 000-character cell in a column of its own: read. A cell over the csv module's 131072
    characters: ``file:LINE: unreadable CSV (field larger than field limit ...)``. 100 000
    cells more than the header has: ``file:LINE: N cells, but the header has 5 columns``. The
    message shows the row cut short.
    """
    gyro = sensorlogger / 'Gyroscope.csv'
    text = gyro.read_text()

    def long_note(lines: list[str]) -> None:
        lines[0] = lines[0].rstrip('\n') + ',note\n'
        lines[50] = lines[50].rstrip('\n') + ',' + 'n' * 100_000 + '\n'
    edit_lines(gyro, long_note)
    assert_ok(csv2bag([sensorlogger], tmp_path, capsys))
    assert_ok(track([sensorlogger], tmp_path, capsys))
    gyro.write_text(text)
    edit_lines(gyro, lambda lines: lines.__setitem__(50, lines[50].rstrip('\n') + ','
                                                     + 'x' * 200_000 + '\n'))
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 51,
                ['unreadable CSV', 'field larger than field limit'])
    gyro.write_text(text)
    edit_lines(gyro, lambda lines: lines.__setitem__(50, lines[50].rstrip('\n') + ',1' * 100_000
                                                     + '\n'))
    line = both_refuse([sensorlogger], tmp_path, capsys, gyro, 51,
                       ['100005 cells, but the header has 5 columns'])
    assert line.endswith(' ...')


def test_mixed_separators(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    """
    Mixed separators: a row, refused at its line; a header, not recognised.

    A row with semicolons (or tabs) in a comma-separated file: ``file:LINE: expected at least
    5 cells``. A header mixing separators is not recognised: the sensor is missing and the file
    is listed as not recognised.
    """
    gyro = sensorlogger / 'Gyroscope.csv'
    text = gyro.read_text()
    for sep in (';', '\t'):
        gyro.write_text(text)
        edit_lines(gyro, lambda lines: lines.__setitem__(40, lines[40].replace(',', sep)))
        both_refuse([sensorlogger], tmp_path, capsys, gyro, 41,
                    ['expected at least 5 cells', 'got 1'])
    ph_gyro = phyphox / 'Gyroscope.csv'
    edit_lines(ph_gyro, lambda lines: lines.__setitem__(0, lines[0].replace(',', ';', 1)))
    both_refuse([phyphox], tmp_path, capsys, phyphox / 'Accelerometer.csv', None,
                ['no gyroscope', 'files not recognised (ignored)', str(ph_gyro)])


def test_decimal_commas(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:
    """
    Decimal commas: read with semicolon or tab separators, refused with comma separators.

    Decimal commas with semicolon (or tab) separators, as phyphox writes them: read, the same
    samples as with points (reader test of all five phyphox dialects:
    test_phone_csv_formats.py::test_phyphox_dialects). Decimal commas in a comma-separated
    file: more cells than the header has, ``file:LINE: 9 cells, but the header has 5 columns``.
    """
    for sep in (';', '\t'):
        variant = copy_export(phyphox, f'phyphox_dc{ord(sep)}')
        for f in variant.rglob('*.csv'):
            f.write_text(f.read_text().replace(',', sep).replace('.', ','))
        assert_read_like(variant, phyphox, tmp_path, capsys)
    gyro = sensorlogger / 'Gyroscope.csv'
    edit_lines(gyro, lambda lines: lines.__setitem__(40, lines[40].replace('.', ',')))
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 41,
                ['9 cells, but the header has 5 columns', 'a decimal comma or a stray comma?'])


def test_unicode_minus_is_read_as_minus(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A Unicode minus sign (U+2212) for '-' in every number: read, the same samples."""
    for folder in (phyphox, sensorlogger):
        variant = copy_export(folder, f'{folder.name}_minus')
        for f in variant.glob('*.csv'):
            text = f.read_text()
            assert ',-' in text or f.name in ('Gravity.csv', 'Metadata.csv')
            f.write_text(text.replace(',-', ',\u2212'))
        assert_read_like(variant, folder, tmp_path, capsys)


def test_duplicated_headers(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    """
    Duplicated headers: a column named twice, or the header line repeated, refused.

    A column named twice: ``file:1: column 'x' ... appears 2 times`` (phyphox: ``two gyro
    columns for axis z``), never the first or last picked silently. The header line repeated
    inside the file (two exports concatenated): ``file:LINE: non-numeric cell 'time'``.
    """
    total = sensorlogger / 'TotalAcceleration.csv'
    text = total.read_text()
    edit_lines(total, lambda lines: lines.__setitem__(
        slice(None), [lines[0].replace('x\n', 'x,x\n')] + [r.replace('\n', ',0\n')
                                                           for r in lines[1:]]))
    both_refuse([sensorlogger], tmp_path, capsys, total, 1,
                ["column 'x' (accelerometer x) appears 2 times", 'columns [5, 6]'])
    total.write_text(text)
    edit_lines(total, lambda lines: lines.insert(150, lines[0]))
    both_refuse([sensorlogger], tmp_path, capsys, total, 151, ["non-numeric cell 'time'"])
    gyro = phyphox / 'Gyroscope.csv'
    edit_lines(gyro, lambda lines: lines.__setitem__(
        slice(None), [lines[0].replace('"Z (rad/s)"', '"Z (rad/s)","Z (rad/s)"')]
        + [r.rstrip('\n') + ',0.0E0\n' for r in lines[1:]]))
    both_refuse([phyphox], tmp_path, capsys, gyro, 1,
                ["two gyro columns for axis z ('Z (rad/s)' and 'Z (rad/s)', columns 4 and 5)"])


def test_missing_values(sensorlogger: Path, tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:
    """
    Missing values: an empty cell, NaN or missing cells, refused at their line.

    An empty cell: ``file:LINE: empty cell '' in column 'y'``; NaN: ``non-numeric cell 'NaN'``
    (expected a finite number); a row without its last cells: ``expected at least 5 cells``
    (reader test: test_phone_csv_errors.py::test_short_row).
    """
    gyro = sensorlogger / 'Gyroscope.csv'
    text = gyro.read_text()
    set_cell(gyro, 41, 3, '')
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 41, ["empty cell '' in column 'y'"])
    gyro.write_text(text)
    set_cell(gyro, 41, 2, 'NaN')
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 41,
                ["non-numeric cell 'NaN' in column 'z'", 'expected a finite number'])
    gyro.write_text(text)
    edit_lines(gyro, lambda lines: lines.__setitem__(40, lines[40].rsplit(',', 2)[0] + '\n'))
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 41, ['expected at least 5 cells', 'got 3'])


def test_header_only(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                     capsys: pytest.CaptureFixture[str]) -> None:
    """
    A file with its header and no rows: ``file:2: no data rows after the header``.

    Reader test: test_phone_csv_errors.py::test_header_only_file.
    """
    for folder in (phyphox, sensorlogger):
        gyro = folder / 'Gyroscope.csv'
        edit_lines(gyro, lambda lines: lines.__delitem__(slice(1, None)))
        both_refuse([folder], tmp_path, capsys, gyro, 2, ['no data rows after the header'])


def test_non_increasing_time(phyphox: Path, sensorlogger: Path, tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    """
    Non-increasing time: backwards refused at its line, a repeated stamp dropped with a note.

    Time going backwards: ``file:LINE: time goes backwards ... on line LINE-1`` with both
    values and their unit (reader test: test_phone_csv_errors.py::
    test_time_backwards_gives_both_values_and_unit). A repeated stamp: the repeat is dropped,
    with a note in the summary; the bag and the track are those without it.
    """
    gyro = sensorlogger / 'Gyroscope.csv'
    text = gyro.read_text()
    edit_lines(gyro, lambda lines: lines.__setitem__(slice(40, 42), [lines[41], lines[40]]))
    both_refuse([sensorlogger], tmp_path, capsys, gyro, 42,
                ["time goes backwards in column 'time'", 'ns since the epoch on line 41'])
    gyro.write_text(text)
    ph_gyro = phyphox / 'Gyroscope.csv'
    edit_lines(ph_gyro, lambda lines: lines.__setitem__(slice(40, 42), [lines[41], lines[40]]))
    both_refuse([phyphox], tmp_path, capsys, ph_gyro, 42,
                ["time goes backwards in column 'Time (s)'", ' s after ', ' s on line 41'])
    repeated = copy_export(sensorlogger, 'repeated')
    edit_lines(repeated / 'Gyroscope.csv', lambda lines: lines.insert(41, lines[41]))
    run = assert_ok(csv2bag([repeated], tmp_path, capsys, quiet=False))
    assert 'dropped 1 gyroscope rows repeating the previous stamp' in ' '.join(run.out.split())
    assert_read_like(repeated, sensorlogger, tmp_path, capsys)


def test_zip_with_two_recordings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """
    A zip holding two recordings (two folders): refused, naming the zip and both folders.

    Reader test of the same in a folder: test_phone_csv_errors.py::
    test_folder_with_subfolder_recordings_is_refused.
    """
    src = tmp_path / 'src'
    write_export('sensorlogger', src / 'walk_1')
    write_export('sensorlogger', src / 'walk_2')
    archive = Path(shutil.make_archive(str(tmp_path / 'two'), 'zip', src))
    both_refuse([archive], tmp_path, capsys, archive, None,
                ['2 recordings found', f'{archive}/walk_1 (', f'{archive}/walk_2 (',
                 'Pass the folder or files of one recording'])


# --- the matrix: bags (track reads them; csv2bag refuses them) ---------------------------------

@pytest.fixture
def recording(tmp_path: Path) -> ImuRecording:
    """Return the synthetic recording, as the readers merge it."""
    return read_recording([write_export('sensorlogger', tmp_path / 'rec_src')])


def write_imu_topics(out: Path, rec: ImuRecording, topics: Sequence[str]) -> None:
    """Write ``rec`` on each of ``topics`` (plus a String topic) with rosbags, as a recorder."""
    types = TYPESTORE.types
    vec, quat = types['geometry_msgs/msg/Vector3'], types['geometry_msgs/msg/Quaternion']
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        text = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=TYPESTORE)
        writer.write(text, int(rec.stamp_ns[0]),
                     TYPESTORE.serialize_cdr(types['std_msgs/msg/String'](data='hi'),
                                             'std_msgs/msg/String'))
        for topic in topics:
            conn = writer.add_connection(topic, IMU_TYPE, typestore=TYPESTORE)
            for stamp, a, g in zip(rec.stamp_ns.tolist(), rec.accel.tolist(),
                                   rec.gyro.tolist()):
                header = types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=stamp // 10**9,
                                                               nanosec=stamp % 10**9),
                    frame_id=topic.strip('/').replace('/', '_'))
                msg = types[IMU_TYPE](
                    header=header,
                    orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=np.zeros(9),
                    angular_velocity=vec(x=g[0], y=g[1], z=g[2]),
                    angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=vec(x=a[0], y=a[1], z=a[2]),
                    linear_acceleration_covariance=np.zeros(9))
                writer.write(conn, stamp, TYPESTORE.serialize_cdr(msg, IMU_TYPE))


def damaged_copies(data: bytes, count: int, seed: int) -> list[bytes]:
    """
    Return ``count`` damaged versions of a file's bytes, the same for a given seed.

    In turn: a few bits flipped anywhere, cut at a random length, a run of random bytes
    written over it, and bytes changed in its last 3000 bytes (an MCAP's summary and footer).
    """
    rng = random.Random(seed)
    out = []
    for k in range(count):
        b = bytearray(data)
        mode = k % 4
        if mode == 0:
            for _ in range(rng.randrange(1, 30)):
                i = rng.randrange(len(b))
                b[i] ^= 1 << rng.randrange(8)
        elif mode == 1:
            del b[rng.randrange(len(b)):]
        elif mode == 2:
            i = rng.randrange(len(b))
            b[i:i + rng.randrange(1, 200)] = bytes(rng.randrange(256) for _ in range(50))
        else:
            for _ in range(5):
                b[rng.randrange(max(0, len(b) - 3000), len(b))] = rng.randrange(256)
        out.append(bytes(b))
    return out


def test_truncated_or_corrupted_mcap(recording: ImuRecording, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """
    A truncated or corrupted MCAP: refused by track in one line, unless it still reads.

    track: a bag whose MCAP is cut short, as a rosbag2 directory or a bare ``.mcap``:
    ``error: BAG: cannot open as a rosbag2 bag: ...``; damaged bytes either still read (a valid
    track) or are refused in one line naming the bag. csv2bag takes phone exports only: a bag
    is refused (``a rosbag2 bag, not a phone-app export``).
    """
    good = tmp_path / 'good'
    write_imu_bag(good, recording)
    mcap = next(good.glob('*.mcap'))
    data = mcap.read_bytes()
    assert_ok(track([good], tmp_path, capsys))
    for bag in (good, mcap):
        assert_refused(csv2bag([bag], tmp_path, capsys), bag, None,
                       ['a rosbag2 bag, not a phone-app export'])
    cut = copy_export(good, 'cut')
    next(cut.glob('*.mcap')).write_bytes(data[:len(data) // 2])
    assert_refused(track([cut], tmp_path, capsys), cut, None,
                   ['cannot open as a rosbag2 bag', 'File end magic is invalid'])
    bare = tmp_path / 'bare.mcap'
    bare.write_bytes(data[:len(data) // 3])
    assert_refused(track([bare], tmp_path, capsys), bare, None, ['cannot open as a rosbag2 bag'])
    refused = 0
    for k, damaged in enumerate(damaged_copies(data, 12, seed=3)):
        bag = copy_export(good, f'damaged_{k}')
        next(bag.glob('*.mcap')).write_bytes(damaged)
        run = track([bag], tmp_path, capsys)
        if run.code == 0:
            assert_ok(run)
        else:
            assert_refused(run, bag)
            refused += 1
    assert refused >= 3  # the three cuts, at least
    (cut / 'metadata.yaml').write_text('{{{ not: yaml\n  at all')
    assert_refused(track([cut], tmp_path, capsys), cut, None,
                   ['cannot open as a rosbag2 bag', 'Could not load YAML'])


def test_bag_without_imu_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """
    A bag without an Imu topic: refused, listing the topics there are.

    track: a bag with no sensor_msgs/Imu topic: ``error: BAG: no sensor_msgs/msg/Imu topic;
    topics present: /odom (nav_msgs/msg/Odometry), ...`` (reader test: test_bag_reader.py::
    test_reader_no_imu_topic). csv2bag: refused as a bag.
    """
    n = 20
    stamps = T0_NS + np.arange(n, dtype=np.int64) * 10_000_000
    zeros = np.zeros(n)
    bag = tmp_path / 'odom_bag'
    write_odometry_bag(bag, stamps, zeros, zeros, zeros, zeros, zeros)
    assert_refused(track([bag], tmp_path, capsys), bag, None,
                   ['no sensor_msgs/msg/Imu topic', '/odom (nav_msgs/msg/Odometry)'])
    assert_refused(csv2bag([bag], tmp_path, capsys), bag, None, ['a rosbag2 bag'])


def test_bag_with_several_imu_topics_needs_topic(recording: ImuRecording, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """
    A bag with several Imu topics: refused naming them, unless ``--topic`` picks one.

    track: several Imu topics: ``error: BAG: several sensor_msgs/msg/Imu topics: /a/imu,
    /b/imu; pick one (topic=..., --topic)``; ``--topic /b/imu`` reads that one; a missing or
    non-Imu ``--topic`` is refused naming the topics (reader test: test_bag_reader.py::
    test_reader_several_imu_topics). ``--topic`` with a phone export is refused.
    """
    bag = tmp_path / 'two_imus'
    write_imu_topics(bag, recording, ['/a/imu', '/b/imu'])
    assert_refused(track([bag], tmp_path, capsys), bag, None,
                   ['several sensor_msgs/msg/Imu topics: /a/imu, /b/imu', '--topic'])
    picked = assert_ok(track([bag], tmp_path, capsys, '--topic', '/b/imu'))
    single = tmp_path / 'single'
    write_imu_bag(single, recording)
    assert picked.output.read_bytes() == assert_ok(track([single], tmp_path, capsys)
                                                   ).output.read_bytes()
    assert_refused(track([bag], tmp_path, capsys, '--topic', '/nope'), bag, None,
                   ['no topic /nope; topics present: /a/imu (sensor_msgs/msg/Imu)'])
    assert_refused(track([bag], tmp_path, capsys, '--topic', '/chatter'), bag, None,
                   ['topic /chatter is std_msgs/msg/String, not sensor_msgs/msg/Imu'])
    export = tmp_path / 'rec_src'
    assert_refused(track([export], tmp_path, capsys, '--topic', '/imu'), export, None,
                   ['--topic applies to bags'])


def test_unknown_storage_format(recording: ImuRecording, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    """
    An unknown storage format or rosbag2 version: refused in one line.

    track: metadata.yaml naming a storage plugin rosbags does not know, an unknown rosbag2
    version, or a ``.db3`` that is no SQLite file: ``error: BAG: cannot open as a rosbag2 bag:
    Storage plugin 'foo' not supported ...`` (one line). csv2bag: refused as a bag.
    """
    good = tmp_path / 'good'
    write_imu_bag(good, recording)
    meta = yaml.safe_load((good / 'metadata.yaml').read_text())
    for key, value, says in (('storage_identifier', 'foo', "Storage plugin 'foo' not supported"),
                             ('version', 99, 'version 99 not supported')):
        bag = copy_export(good, f'bag_{key}')
        changed = {**meta['rosbag2_bagfile_information'], key: value}
        (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information':
                                                           changed}))
        assert_refused(track([bag], tmp_path, capsys), bag, None,
                       ['cannot open as a rosbag2 bag', says])
        assert_refused(csv2bag([bag], tmp_path, capsys), bag, None, ['a rosbag2 bag'])
    db3 = tmp_path / 'x.db3'
    db3.write_bytes(bytes(range(256)) * 8)
    assert_refused(track([db3], tmp_path, capsys), db3, None,
                   ['cannot open as a rosbag2 bag', 'not a database'])
    assert_refused(csv2bag([db3], tmp_path, capsys), db3, None, ['a rosbag2 bag'])


# --- regressions: tracebacks and wrong messages this matrix found in imu_planar_odom.io ---------

def test_out_of_range_times_are_refused_at_their_line(phyphox: Path, sensorlogger: Path,
                                                      tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    """
    Times that no bag stamp holds are refused at their line, not wrapped round or crashed on.

    The cases: a 19-digit epoch-ns time beyond int64 (not cast to -2**63), a negative epoch
    time, a phyphox time of 9.9E300 s, a meta/time.csv START at 1.7E19 s (no OverflowError),
    and ``--start-time`` after 2038 (a message naming the file, no traceback).
    """
    gyro = sensorlogger / 'Gyroscope.csv'
    text = gyro.read_text()
    for line, cell, says in ((2, '9700000000007000000', 'is out of range'),
                             (N + 1, '9700000000007000000', 'is out of range'),
                             (2, '-1700000000007000000', 'lies at 1916-02-18T01:46:39.993Z'),
                             (N + 1, '2200000000000000000', 'lies at 2039-')):
        gyro.write_text(text)
        set_cell(gyro, line, 0, cell)
        both_refuse([sensorlogger], tmp_path, capsys, gyro, line, [says])
    ph_gyro = phyphox / 'Gyroscope.csv'
    ph_text = ph_gyro.read_text()
    set_cell(ph_gyro, N + 1, 0, '9.9E300')
    both_refuse([phyphox], tmp_path, capsys, ph_gyro, N + 1,
                ["time 9.9e+300 s in column 'Time (s)' lies at inf ns since the epoch",
                 'expected a UTC time from 1970 to 2038-01-19'])
    ph_gyro.write_text(ph_text)
    meta = phyphox / 'meta' / 'time.csv'
    meta_text = meta.read_text()
    edit_lines(meta, lambda lines: lines.__setitem__(1, lines[1].replace('E9', 'E19', 1)))
    both_refuse([phyphox], tmp_path, capsys, meta, 2,
                ["START system time '1.700000000000000E19' s"])
    meta.write_text(meta_text)
    (phyphox / 'meta' / 'time.csv').unlink()
    for start in ('2039-01-01T00:00:00Z', '1e30'):
        for tool in (csv2bag, track):
            run = tool([phyphox], tmp_path, capsys, '--start-time', start)
            assert run.code == 2 and run.err.startswith('error: start_time_ns must be a UTC '
                                                        'time from 1970 to 2038-01-19')
            assert run.err.count('\n') == 1 and list(run.output.parent.iterdir()) == []


def test_absurd_readings_are_refused_at_their_line(phyphox: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """
    A reading beyond ±1e6 (no phone measures it) is refused at its line.

    1E308 must not reach the noise estimate (``error: gyro_cov: ...`` naming no file) nor
    the interpolation between 1E308 and -1E308 (``error: accel: sample 99 ... is not
    finite``), and track prints no numpy RuntimeWarning.
    """
    gyro, accel = phyphox / 'Gyroscope.csv', phyphox / 'Accelerometer.csv'
    text = gyro.read_text()
    set_cell(gyro, 101, 2, '1E308')
    both_refuse([phyphox], tmp_path, capsys, gyro, 101,
                ["reading '1E308' in column 'Y (rad/s)' is beyond ±1e+06"])
    gyro.write_text(text)
    set_cell(accel, 101, 2, '-2.5E6')
    both_refuse([phyphox], tmp_path, capsys, accel, 101,
                ["reading '-2.5E6' in column 'Y (m/s^2)' is beyond ±1e+06"])


def test_matlab_and_sensorlog_time_overflows(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """
    Overflowing MATLAB and SensorLog times are refused at their line.

    A MATLAB timetable hour of 20 digits and a SensorLog first-row accelerometer stamp of
    1e300 s raise no OverflowError (a traceback): each is refused at its line.
    """
    matlab = tmp_path / 'matlab'
    matlab.mkdir()
    stamps = [f'25-Nov-2025 12:07:{i / 100:06.3f}' for i in range(N)]
    (matlab / 'acceleration.csv').write_text(
        'Timestamp,X,Y,Z\n' + ''.join(f'{s},0.01,0,9.8\n' for s in stamps))
    stamps[50] = '25-Nov-2025 99999999999999999999:07:00.500'
    (matlab / 'gyroscope.csv').write_text(
        'Timestamp,X,Y,Z\n' + ''.join(f'{s},0,0,0.01\n' for s in stamps))
    both_refuse([matlab], tmp_path, capsys, matlab / 'gyroscope.csv', 52,
                ["unreadable time '25-Nov-2025 99999999999999999999:07:00.500'"])
    log = tmp_path / 'sensorlog.csv'
    rows = ['loggingTime(txt),accelerometerTimestamp_sinceReboot(s),'
            'accelerometerAccelerationX(G),accelerometerAccelerationY(G),'
            'accelerometerAccelerationZ(G),gyroTimestamp_sinceReboot(s),gyroRotationX(rad/s),'
            'gyroRotationY(rad/s),gyroRotationZ(rad/s)']
    rows += [f'2019-03-20 14:57:{43 + i / 100:06.3f} +0100,{1000 + i / 100:.3f},0,0,-1,'
             f'{1000.002 + i / 100:.3f},0,0,0.001' for i in range(N)]
    log.write_text('\n'.join(rows) + '\n')
    assert_ok(csv2bag([log], tmp_path, capsys))
    log.write_text('\n'.join(rows).replace(',1000.000,', ',1e300,', 1) + '\n')
    both_refuse([log], tmp_path, capsys, log, 2,
                ["unusable cell '1e300' in column 'accelerometerTimestamp_sinceReboot(s)'"])


def test_bag_reader_turns_any_damage_into_one_bag_error(recording: ImuRecording,
                                                        tmp_path: Path) -> None:
    """
    Any damage to an MCAP is one BagError line naming the bag.

    Damaged MCAP bytes can make rosbags raise MemoryError, OverflowError, struct.error or
    KeyError, and an unreadable metadata.yaml a message of several lines: each becomes one
    BagError line naming the bag, never a traceback from track.
    """
    good = tmp_path / 'good'
    write_imu_bag(good, recording)
    data = next(good.glob('*.mcap')).read_bytes()
    bare = tmp_path / 'damaged.mcap'
    refused = 0
    for damaged in damaged_copies(data, 200, seed=7):
        bare.write_bytes(damaged)
        try:
            read_imu_bag(bare)
        except BagError as err:
            text = str(err)
            assert text.startswith(f'{bare}: ') and '\n' not in text and len(text) < 500, text
            refused += 1
    assert refused >= 50  # every cut and most other damage


def test_messages_stay_short_and_say_why(sensorlogger: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """
    Messages stay short and say why: a quote left open.

    A quote left open makes the rest of the file one cell: the message shows the row cut
    short and says the quote is not closed, not the whole cell.
    """
    gyro = sensorlogger / 'Gyroscope.csv'
    edit_lines(gyro, lambda lines: lines.__setitem__(25, '"' + lines[25]))
    line = both_refuse([sensorlogger], tmp_path, capsys, gyro, 26,
                       ['expected at least 5 cells', 'a quote opened on this line is not closed'])
    assert len(line) < 600 and line.endswith(' ...')


def test_unreadable_file_is_refused_naming_it(sensorlogger: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """
    A file the OS cannot read is refused naming it.

    The OSError must not escape the readers (``error: [Errno 5] Input/output error`` naming
    no file, or a traceback from track). ``/proc/self/mem`` is a regular
    file whose read fails with EIO; a file without read permission does the same for a user
    that is not root.
    """
    cases: list[Path] = []
    if Path('/proc/self/mem').is_file():
        cases.append(Path('/proc/self/mem'))
    if hasattr(os, 'geteuid') and os.geteuid() != 0:
        locked = sensorlogger / 'Gyroscope.csv'
        locked.chmod(0)
        cases.append(locked)
    if not cases:
        pytest.skip('no unreadable file to try here')
    for path in cases:
        inputs = [sensorlogger] if path.parent == sensorlogger else [path]
        both_refuse(inputs, tmp_path, capsys, path, None, ['cannot read it ('])
