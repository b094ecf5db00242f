"""The csv2bag command: exit codes, error lines, --force, the summary and --help."""

from __future__ import annotations

import io
from pathlib import Path
import re
import signal
import subprocess
import sys

from imu_planar_odom.cli.csv2bag import (
    command, main, parse_columns, parse_start_time, parse_variances)
from imu_planar_odom.cli.progress import Progress
from imu_planar_odom.io.bag_reader import read_imu_bag
from imu_planar_odom.io.errors import InputError, TerminatedError
from imu_planar_odom.io.recording import find_gaps, ImuRecording
import numpy as np
import pytest

T0_MS = 1_719_687_296_000   # 2024-06-29T18:54:56Z


def write_matlab_export(folder: Path, n: int = 200, gap_after: int | None = None) -> Path:
    """
    Write a MATLAB Mobile style export: acceleration.csv and gyroscope.csv, ms since epoch.

    The phone lies face-up (+9.81 on z) and turns slowly about z at 0.2 rad/s. With
    ``gap_after`` the sample times jump by 1 s after that sample in both files.
    """
    folder.mkdir(parents=True, exist_ok=True)
    t = T0_MS + np.arange(n) * 10
    if gap_after is not None:
        t[gap_after + 1:] += 1000
    rng = np.random.default_rng(5)
    with (folder / 'acceleration.csv').open('w') as f:
        f.write('timestamp,X,Y,Z\n')
        for i in range(n):
            a = rng.normal(0, 0.01, 3)
            f.write(f'{t[i]},{a[0]:.6f},{a[1]:.6f},{9.81 + a[2]:.6f}\n')
    with (folder / 'gyroscope.csv').open('w') as f:
        f.write('timestamp,X,Y,Z\n')
        for i in range(n):
            g = rng.normal(0, 0.001, 3)
            f.write(f'{t[i] + 2},{g[0]:.6f},{g[1]:.6f},{0.2 + g[2]:.6f}\n')
    return folder


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run main(argv) and return (exit code, stdout, stderr)."""
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_matlab_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A MATLAB Mobile export becomes a bag whose values and stamps match the CSV."""
    export = write_matlab_export(tmp_path / 'export')
    out = tmp_path / 'walk_bag'
    code, stdout, stderr = run([str(export), '-o', str(out), '--topic', '/phone/imu',
                                '--frame-id', 'phone', '--format', 'matlab'], capsys)
    assert (code, stderr) == (0, '')
    bag = read_imu_bag(out)
    rec = bag.recording
    gyro_csv = np.loadtxt(export / 'gyroscope.csv', delimiter=',', skiprows=1)
    # The gyroscope's stamps are the time base; every stamp is one of its rows, in ns.
    gyro_ns = gyro_csv[:, 0].astype(np.int64) * 1_000_000
    assert set(rec.stamp_ns.tolist()) <= set(gyro_ns.tolist())
    rows = np.searchsorted(gyro_ns, rec.stamp_ns)
    np.testing.assert_array_equal(rec.gyro, gyro_csv[rows, 1:])
    assert np.allclose(rec.accel[:, 2], 9.81, atol=0.05)
    assert bag.topic == '/phone/imu' and bag.frame_id == 'phone'
    assert (np.diag(bag.covariances.accel) > 0).all()
    assert f'samples:     {len(rec)}' in stdout
    assert 'format:      matlab' in stdout
    assert 'rate:        100.00 Hz' in stdout
    assert 'topic:       /phone/imu (sensor_msgs/msg/Imu; QoS reliable, volatile, keep_last 10)' \
        in stdout
    assert 'frame_id:    phone' in stdout
    assert f'output:      {out}' in stdout
    assert 'gaps:        none' in stdout
    assert 'time base:' in stdout and 'duration:' in stdout and 'units:' in stdout


def test_auto_format_and_gaps(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--format auto detects MATLAB; a 1 s jump is reported as one gap."""
    export = write_matlab_export(tmp_path / 'export', n=300, gap_after=150)
    code, stdout, stderr = run([str(export), '-o', str(tmp_path / 'bag')], capsys)
    assert code == 0, stderr
    assert 'format:      matlab' in stdout
    # 1 s of both sensors missing; the gyro sample that falls in the accelerometer's hole is
    # dropped too (not interpolated across), so the gap reads 1.01-1.02 s.
    assert re.search(r'gaps: +1 intervals > 5 x median dt 10 ms \(largest 1\.0[12]0 s\)', stdout)


def test_explicit_covariances(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--accel-cov VAR and --gyro-cov VX,VY,VZ are written as diagonal covariances."""
    export = write_matlab_export(tmp_path / 'export')
    out = tmp_path / 'bag'
    code, stdout, _ = run([str(export), '-o', str(out), '--accel-cov', '0.0004',
                           '--gyro-cov', '1e-6,2e-6,3e-6'], capsys)
    assert code == 0
    cov = read_imu_bag(out).covariances
    np.testing.assert_array_equal(cov.accel, np.diag([0.0004] * 3))
    np.testing.assert_array_equal(cov.gyro, np.diag([1e-6, 2e-6, 3e-6]))
    assert 'accel given' in stdout and 'gyro given' in stdout


def test_existing_output_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An existing OUT is refused with exit 2 and left alone; --force replaces it."""
    export = write_matlab_export(tmp_path / 'export')
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'old.txt').write_text('old')
    code, stdout, stderr = run([str(export), '-o', str(out)], capsys)
    assert code == 2
    assert stdout == ''
    assert stderr == f'error: {out}: already exists; pass --force to replace it\n'
    assert (out / 'old.txt').read_text() == 'old'

    code, stdout, stderr = run([str(export), '-o', str(out), '--force', '--quiet'], capsys)
    assert (code, stdout, stderr) == (0, '', '')
    assert not (out / 'old.txt').exists()
    assert len(read_imu_bag(out).recording) > 0


def test_bad_csv_is_one_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A malformed row gives exit 2 and exactly one 'error: file:line: ...' line; no OUT."""
    export = write_matlab_export(tmp_path / 'export')
    lines = (export / 'gyroscope.csv').read_text().splitlines()
    lines[7] = lines[7].split(',')[0] + ',abc,0,0'
    (export / 'gyroscope.csv').write_text('\n'.join(lines) + '\n')
    out = tmp_path / 'bag'
    code, stdout, stderr = run([str(export), '-o', str(out)], capsys)
    assert code == 2
    assert stdout == ''
    assert stderr.count('\n') == 1 and stderr.startswith('error: ')
    assert 'gyroscope.csv:8' in stderr
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['export']


def test_missing_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A path that does not exist is an input error (exit 2)."""
    code, _, stderr = run([str(tmp_path / 'nope'), '-o', str(tmp_path / 'bag')], capsys)
    assert code == 2
    assert stderr.startswith('error: ') and str(tmp_path / 'nope') in stderr
    assert not (tmp_path / 'bag').exists()


def test_output_inside_input_refused(tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """--force onto the input folder itself is refused (it would delete the input)."""
    export = write_matlab_export(tmp_path / 'export')
    code, _, stderr = run([str(export), '-o', str(export), '--force'], capsys)
    assert code == 2
    assert 'is or contains the input' in stderr
    assert (export / 'acceleration.csv').exists()


@pytest.mark.parametrize('argv, message', [
    ([], 'the following arguments are required'),
    (['x.csv'], 'the following arguments are required: -o/--output'),
    (['x.csv', '-o', 'b', '--accel-unit', 'furlong'], 'invalid choice'),
    (['x.csv', '-o', 'b', '--format', 'excel'], 'invalid choice'),
    (['x.csv', '-o', 'b', '--start-time', 'yesterday'], 'expected epoch seconds or ISO 8601'),
    (['x.csv', '-o', 'b', '--accel-cov', '1,2'], 'expected 1 or 3 variances'),
    (['x.csv', '-o', 'b', '--gyro-cov', '-1'], 'must be finite and >= 0'),
    (['x.csv', '-o', 'b', '--columns', 't'], 'expected KEY=COLUMN'),
])
def test_usage_errors_exit_2(argv: list[str], message: str,
                             capsys: pytest.CaptureFixture[str]) -> None:
    """Argparse errors exit 2 with the parser's message."""
    code, stdout, stderr = run(argv, capsys)
    assert code == 2
    assert stdout == ''
    assert message in stderr


def test_bad_topic_refused_before_reading(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A topic that is not fully qualified is refused (exit 2) without reading the input."""
    code, _, stderr = run([str(tmp_path / 'missing'), '-o', str(tmp_path / 'b'), '--topic',
                           'imu'], capsys)
    assert code == 2
    assert stderr.startswith("error: topic 'imu': not a fully qualified")


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    """--help exits 0 and explains formats, units, frames, time base, QoS and an example."""
    code, stdout, _ = run(['--help'], capsys)
    assert code == 0
    for needle in ('sensorlogger', 'phyphox', 'sensorlog', 'matlab', 'generic',
                   '+9.81 on z', 'rad/s', 'm/s^2', 'REP-103', 'time base', 'UTC epoch',
                   '--start-time', 'reliable, volatile, keep_last 10', 'example:',
                   'orientation_covariance[0] = -1'):
        assert needle in stdout, needle


def test_console_script_runs(tmp_path: Path) -> None:
    """The module runs as a program and returns the exit code to the shell."""
    proc = subprocess.run([sys.executable, '-m', 'imu_planar_odom.cli.csv2bag',
                           str(tmp_path / 'nope'), '-o', str(tmp_path / 'bag')],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert proc.stderr.startswith('error: ')


def fake_recording(n: int = 100) -> ImuRecording:
    """Return a 50 Hz recording built directly (no CSV)."""
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 20_000_000
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + np.linspace(0, 1e-3, n)[:, None]
    gyro = np.zeros((n, 3))
    return ImuRecording(stamps, accel, gyro, 'generic', time_base='given by the test',
                        sources=('fake.csv',), notes=('a note',))


def test_command_with_injected_reader(tmp_path: Path) -> None:
    """command() passes the options to the reader and prints the summary to stdout."""
    seen: dict[str, object] = {}

    def reader(inputs: list[Path], **kwargs: object) -> ImuRecording:
        seen.update(kwargs, inputs=inputs)
        return fake_recording()

    stdout, stderr = io.StringIO(), io.StringIO()
    out = tmp_path / 'bag'
    code = command([Path('fake.csv')], out, fmt='generic', columns={'t': 'time'},
                   accel_unit='g', gyro_unit='deg/s', time_unit='ms', start_time_ns=5,
                   stdout=stdout, stderr=stderr, reader=reader)
    assert code == 0, stderr.getvalue()
    assert seen['fmt'] == 'generic' and seen['columns'] == {'t': 'time'}
    assert (seen['accel_unit'], seen['gyro_unit'], seen['time_unit']) == ('g', 'deg/s', 'ms')
    assert seen['start_time_ns'] == 5
    text = stdout.getvalue()
    assert 'samples:     100' in text and 'rate:        50.00 Hz' in text
    assert 'duration:    1.980 s' in text
    assert 'accel g, gyro deg/s, time ms (as given)' in text
    assert 'time base:   given by the test' in text
    assert 'note:        a note' in text
    assert stderr.getvalue() == ''


def test_command_reader_error(tmp_path: Path) -> None:
    """An InputError from the reader is one line with its file:line, exit 2."""
    def reader(inputs: list[Path], **kwargs: object) -> ImuRecording:
        raise InputError('rec/Gyroscope.csv', "expected a number in column 'x', got 'abc'", 12)

    stderr = io.StringIO()
    code = command([Path('rec')], tmp_path / 'bag', stdout=io.StringIO(), stderr=stderr,
                   reader=reader)
    assert code == 2
    assert stderr.getvalue() == ('error: rec/Gyroscope.csv:12: expected a number in column '
                                 "'x', got 'abc'\n")


def test_command_interrupted(tmp_path: Path) -> None:
    """Ctrl-C while reading exits 130 and leaves nothing."""
    def reader(inputs: list[Path], **kwargs: object) -> ImuRecording:
        raise KeyboardInterrupt

    stderr = io.StringIO()
    code = command([Path('rec')], tmp_path / 'bag', stdout=io.StringIO(), stderr=stderr,
                   reader=reader)
    assert code == 130
    assert stderr.getvalue().startswith('error: interrupted')
    assert list(tmp_path.iterdir()) == []


def test_command_terminated(tmp_path: Path) -> None:
    """SIGTERM (as TerminatedError) exits 128 + 15 and leaves nothing."""
    def reader(inputs: list[Path], **kwargs: object) -> ImuRecording:
        raise TerminatedError(signal.SIGTERM)

    stderr = io.StringIO()
    code = command([Path('rec')], tmp_path / 'bag', stdout=io.StringIO(), stderr=stderr,
                   reader=reader)
    assert code == 143
    assert stderr.getvalue().startswith('error: terminated by SIGTERM')
    assert list(tmp_path.iterdir()) == []


def test_parse_start_time() -> None:
    """Epoch seconds are exact to the ns; ISO 8601 honours offsets and defaults to UTC."""
    assert parse_start_time('1719687296.123456789') == 1_719_687_296_123_456_789
    assert parse_start_time('1719687296') == 1_719_687_296_000_000_000
    assert parse_start_time('2024-06-29T18:54:56Z') == 1_719_687_296_000_000_000
    assert parse_start_time('2024-06-29T18:54:56') == 1_719_687_296_000_000_000
    assert parse_start_time('2024-06-29T20:54:56.25+02:00') == 1_719_687_296_250_000_000
    for bad in ('soon', '-1', 'nan', '1969-12-31T23:59:59Z'):
        with pytest.raises(ValueError):
            parse_start_time(bad)


def test_parse_variances_and_columns() -> None:
    """One variance fills the diagonal; three set it; columns split on ',' and '='."""
    np.testing.assert_array_equal(parse_variances('0.5', 'u'), np.diag([0.5] * 3))
    np.testing.assert_array_equal(parse_variances('1, 2, 3', 'u'), np.diag([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError):
        parse_variances('inf', 'u')
    assert parse_columns('t=time (s),ax=a x') == {'t': 'time (s)', 'ax': 'a x'}
    with pytest.raises(ValueError, match='twice'):
        parse_columns('t=a,t=b')


def test_find_gaps() -> None:
    """Intervals above GAP_FACTOR (5) x the median count as gaps."""
    stamps = np.cumsum([0] + [10] * 20 + [51] + [10] * 5 + [100]).astype(np.int64) * 10**6
    gaps, median = find_gaps(stamps)
    assert gaps.tolist() == [20, 26]
    assert median == pytest.approx(10e6)
    assert find_gaps(stamps[:2])[0].size == 0
    assert find_gaps(stamps, factor=20.0)[0].size == 0
    assert find_gaps(np.cumsum([0] + [10] * 20 + [49]).astype(np.int64))[0].size == 0


class _Tty(io.StringIO):
    """A StringIO that claims to be a terminal."""

    def isatty(self) -> bool:
        """Return True."""
        return True


def test_progress_draws_only_on_a_terminal() -> None:
    """Progress overwrites one line on a terminal, erases it at the end, and is silent else."""
    tty = _Tty()
    with Progress('writing', tty, delay_s=0.0, interval_s=0.0) as bar:
        bar(1, 4)
        bar(2, 4)
    assert tty.getvalue() == ('\rwriting:  25% (1/4)\x1b[K\rwriting:  50% (2/4)\x1b[K'
                              '\r\x1b[K')
    for stream, quiet in ((io.StringIO(), False), (_Tty(), True)):
        with Progress('reading', stream, quiet=quiet, delay_s=0.0, interval_s=0.0) as bar:
            bar(1, 2)
        assert stream.getvalue() == ''
    mb = _Tty()
    Progress('reading', mb, delay_s=0.0, interval_s=0.0, unit='B')(2_500_000, 10_000_000)
    assert mb.getvalue() == '\rreading:  25% (2.5/10.0 MB)\x1b[K'
    late = _Tty()
    with Progress('reading', late, delay_s=60.0) as bar:
        bar(1, 2)
    assert late.getvalue() == ''


def reference_payloads(rec: ImuRecording, frame_id: str, accel_cov: np.ndarray,
                       gyro_cov: np.ndarray) -> list[tuple[int, bytes]]:
    """Return (log time, payload) of the bag the message-object writer made of ``rec``."""
    from imu_planar_odom.io.bag_writer import TYPESTORE
    t = TYPESTORE.types
    out = []
    for stamp, a, g in zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()):
        sec, nanosec = divmod(stamp, 1_000_000_000)
        msg = t['sensor_msgs/msg/Imu'](
            header=t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                frame_id=frame_id),
            orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=0.0),
            orientation_covariance=np.r_[-1.0, np.zeros(8)],
            angular_velocity=t['geometry_msgs/msg/Vector3'](x=g[0], y=g[1], z=g[2]),
            angular_velocity_covariance=gyro_cov.reshape(9),
            linear_acceleration=t['geometry_msgs/msg/Vector3'](x=a[0], y=a[1], z=a[2]),
            linear_acceleration_covariance=accel_cov.reshape(9))
        out.append((stamp, bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))))
    return out


@pytest.mark.parametrize('fmt', ['phyphox', 'sensorlogger'])
def test_csv2bag_payloads_equal_the_message_object_converter(tmp_path: Path, fmt: str,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    """
    csv2bag (numpy CDR, chunks of 256 messages) writes rosbags' serialisation, byte for byte.

    The reference serialises one message object per sample of the same recording with rosbags'
    ``serialize_cdr``.
    """
    from imu_planar_odom.io import bag_writer
    from imu_planar_odom.io.convert import csv2bag
    from imu_planar_odom.io.noise import estimate_rest_covariance
    from imu_planar_odom.io.phone_csv import read_recording
    from imu_planar_odom.io.phone_export import write_phone_export
    from rosbags.rosbag2 import Reader
    monkeypatch.setattr(bag_writer, 'WRITE_CHUNK', 256)
    rng = np.random.default_rng(3)
    n = 2500
    start = 1_719_687_296_000_000_000
    accel_ns = start + 5_000_000 + np.cumsum(rng.integers(9_000_000, 11_000_000, n))
    accel = rng.normal(0, 0.3, (n, 3)) + [0, 0, 9.81]
    gyro = rng.normal(0, 0.2, (n, 3))
    export = tmp_path / 'export'
    write_phone_export(fmt, export, start, accel_ns, accel, accel_ns + 2_000_000, gyro)
    rec, summary = csv2bag([export], tmp_path / 'bag', frame_id='phone/imu_link')
    with Reader(tmp_path / 'bag') as reader:
        got = [(t, bytes(raw)) for _, t, raw in reader.messages()]
    read = read_recording([export])
    acov, gcov = estimate_rest_covariance(read.stamp_ns, read.accel, read.gyro)
    assert got == reference_payloads(read, 'phone/imu_link', acov, gcov)
    assert rec.stamp_ns.tobytes() == read.stamp_ns.tobytes() and rec.notes == read.notes
    assert summary.message_count == len(read) > 2000
