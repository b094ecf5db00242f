"""Bad input, folder/zip expansion and recording selection of the phone CSV readers."""

from __future__ import annotations

from pathlib import Path
import zipfile

from imu_planar_odom.io.errors import (
    InputError, MissingSensorError, MultipleRecordingsError, OptionError, UnknownFormatError)
from imu_planar_odom.io.phone_csv import detect_format, FORMATS, read_recording
import pytest

SL_HEADER = 'time,seconds_elapsed,z,y,x\n'
PH_ACC = '"Time (s)","Acceleration x (m/s^2)","Acceleration y (m/s^2)","Acceleration z (m/s^2)"\n'
PH_GYR = '"Time (s)","Gyroscope x (rad/s)","Gyroscope y (rad/s)","Gyroscope z (rad/s)"\n'


def sl_rows(n: int, z: float, t0: int = 1_700_000_000_000_000_000, dt: int = 10_000_000,
            ) -> str:
    """Return n Sensor Logger rows with constant z (x = y = 0)."""
    return ''.join(f'{t0 + i * dt},{i * dt * 1e-9},{z},0.0,0.0\n' for i in range(n))


def ph_rows(n: int, z: float, dt: float = 0.01) -> str:
    """Return n phyphox rows with constant z (x = y = 0)."""
    return ''.join(f'{i * dt:.9E},0.0E0,0.0E0,{z:.9E}\n' for i in range(n))


def write_sl(folder: Path, gyro: bool = True) -> Path:
    """Write a minimal Sensor Logger export."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'TotalAcceleration.csv').write_text(SL_HEADER + sl_rows(20, 9.81))
    if gyro:
        (folder / 'Gyroscope.csv').write_text(SL_HEADER + sl_rows(20, 0.1))
    return folder


def write_ph(folder: Path, accel: bool = True, gyro: bool = True) -> Path:
    """Write a minimal phyphox export."""
    folder.mkdir(parents=True, exist_ok=True)
    if accel:
        (folder / 'Accelerometer.csv').write_text(PH_ACC + ph_rows(20, 9.81))
    if gyro:
        (folder / 'Gyroscope.csv').write_text(PH_GYR + ph_rows(20, 0.1))
    return folder


def where(path: Path, line: int) -> str:
    """Return the ``file:line`` prefix a message must start with."""
    return f'{path}:{line}: '


# --- line-numbered data errors -------------------------------------------------------------------

def test_non_numeric_cell_names_file_line_cell_and_column(tmp_path: Path) -> None:
    folder = write_ph(tmp_path / 'p')
    rows = ph_rows(20, 0.1).splitlines(keepends=True)
    rows[6] = rows[6].replace('0.0E0', 'abc', 1)
    (folder / 'Gyroscope.csv').write_text(PH_GYR + ''.join(rows))
    with pytest.raises(InputError) as info:
        read_recording([folder])
    msg = str(info.value)
    assert msg.startswith(where(folder / 'Gyroscope.csv', 8))
    assert "'abc'" in msg and "'Gyroscope x (rad/s)'" in msg
    assert info.value.line == 8


def test_line_numbers_survive_quoted_newlines_blank_lines_and_crlf(tmp_path: Path) -> None:
    path = tmp_path / 'g.csv'
    body = ('t,note,ax,ay,az,gx,gy,gz\r\n'
            '0,"two\r\nlines",0,0,9.8,0,0,0\r\n'  # lines 2-3
            '\r\n'  # line 4, blank
            '1,"x",0,0,9.8,0,0,0\r\n'  # line 5
            '2,"a ""quoted"" word",0,0,9.8,0,0,oops\r\n')  # line 6
    path.write_bytes(body.encode())
    cols = {'t': 't', 'ax': 'ax', 'ay': 'ay', 'az': 'az', 'gx': 'gx', 'gy': 'gy', 'gz': 'gz'}
    with pytest.raises(InputError) as info:
        read_recording([path], fmt='generic', columns=cols, start_time_ns=0)
    assert str(info.value).startswith(where(path, 6))
    assert "'oops'" in str(info.value) and "'gz'" in str(info.value)


def test_decimal_comma_dialect_error_line(tmp_path: Path) -> None:
    folder = tmp_path / 'p'
    write_ph(folder)
    header = PH_GYR.replace(',', ';')
    rows = [f'{i * 0.01:.9E};0;0;{0.1:.9E}'.replace('.', ',') for i in range(10)]
    rows[3] += 'x'
    (folder / 'Gyroscope.csv').write_text(header + '\n'.join(rows) + '\n')
    with pytest.raises(InputError) as info:
        read_recording([folder])
    assert str(info.value).startswith(where(folder / 'Gyroscope.csv', 5))
    assert "'1,000000000E-01x'" in str(info.value)


def test_missing_column_lists_headers(tmp_path: Path) -> None:
    folder = write_sl(tmp_path / 's')
    (folder / 'Gyroscope.csv').write_text('time,seconds_elapsed,z,y\n1,0,0,0\n')
    with pytest.raises(InputError) as info:
        read_recording([folder])
    msg = str(info.value)
    assert msg.startswith(where(folder / 'Gyroscope.csv', 1))
    assert "missing column 'x'" in msg and "'seconds_elapsed'" in msg


def test_time_backwards_gives_both_values_and_unit(tmp_path: Path) -> None:
    folder = tmp_path / 'm'
    folder.mkdir()
    (folder / 'acceleration.csv').write_text(
        'timestamp,X,Y,Z\n1000,0,0,9.8\n1010,0,0,9.8\n1005,0,0,9.8\n1020,0,0,9.8\n')
    (folder / 'gyroscope.csv').write_text('timestamp,X,Y,Z\n1000,0,0,0\n1010,0,0,0\n')
    with pytest.raises(InputError) as info:
        read_recording([folder])
    msg = str(info.value)
    assert msg.startswith(where(folder / 'acceleration.csv', 4))
    assert '1005 ms' in msg and '1010 ms' in msg and 'backwards' in msg


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / 'Gyroscope.csv'
    path.write_text('')
    with pytest.raises(InputError, match='empty file') as info:
        read_recording([path])
    assert str(info.value).startswith(where(path, 1))


def test_header_only_file(tmp_path: Path) -> None:
    folder = write_sl(tmp_path / 's')
    (folder / 'Gyroscope.csv').write_text(SL_HEADER)
    with pytest.raises(InputError, match='no data rows') as info:
        read_recording([folder])
    assert str(info.value).startswith(where(folder / 'Gyroscope.csv', 2))


def test_short_row(tmp_path: Path) -> None:
    folder = write_sl(tmp_path / 's')
    (folder / 'Gyroscope.csv').write_text(SL_HEADER + sl_rows(3, 0.1) + '5,0.1,0.0\n')
    with pytest.raises(InputError, match='expected at least 5 cells') as info:
        read_recording([folder])
    assert str(info.value).startswith(where(folder / 'Gyroscope.csv', 5))


def test_unknown_format_lists_headers(tmp_path: Path) -> None:
    path = tmp_path / 'data.csv'
    path.write_text('foo,bar\n1,2\n')
    with pytest.raises(UnknownFormatError) as info:
        read_recording([path])
    assert str(info.value).startswith(where(path, 1))
    assert "['foo', 'bar']" in str(info.value)
    with pytest.raises(UnknownFormatError, match="'foo', 'bar'"):
        detect_format([tmp_path])


def test_explicit_format_mismatch(tmp_path: Path) -> None:
    folder = write_sl(tmp_path / 's')
    with pytest.raises(UnknownFormatError, match='phyphox headers'):
        read_recording([folder / 'Gyroscope.csv', folder / 'TotalAcceleration.csv'],
                       fmt='phyphox')


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / 'x.csv'
    path.write_bytes(b'time,seconds_elapsed,z,y,x\n\xff\xfe,1\n')
    with pytest.raises(InputError, match='UTF-8'):
        read_recording([path])


def test_no_such_path(tmp_path: Path) -> None:
    with pytest.raises(InputError, match='no such file'):
        read_recording([tmp_path / 'nope'])


def test_options_are_checked() -> None:
    assert 'auto' not in FORMATS and 'phyphox' in FORMATS
    with pytest.raises(OptionError, match='unknown format'):
        read_recording(['x'], fmt='excel')
    with pytest.raises(OptionError, match='gyro_unit'):
        read_recording(['x'], gyro_unit='rpm')
    with pytest.raises(ValueError, match="'gz'"):
        read_recording(['x'], fmt='generic', columns={'t': 't', 'ax': 'a', 'ay': 'b',
                                                      'az': 'c', 'gx': 'd', 'gy': 'e'})


def test_generic_missing_mapped_column(tmp_path: Path) -> None:
    path = tmp_path / 'g.csv'
    path.write_text('t,ax,ay,az,gx,gy\n0,0,0,9.8,0,0\n')
    cols = {'t': 't', 'ax': 'ax', 'ay': 'ay', 'az': 'az', 'gx': 'gx', 'gy': 'gy', 'gz': 'gz'}
    with pytest.raises(InputError, match="missing column 'gz'") as info:
        read_recording([path], fmt='generic', columns=cols)
    assert str(info.value).startswith(where(path, 1))


# --- missing sensors ---------------------------------------------------------------------------

def test_phyphox_gyro_only_is_missing_accelerometer(tmp_path: Path) -> None:
    folder = write_ph(tmp_path / 'p', accel=False)
    with pytest.raises(MissingSensorError) as info:
        read_recording([folder])
    assert 'no accelerometer' in str(info.value)
    assert 'Gyroscope x (rad/s)' in str(info.value)


def test_sensorlogger_without_gyroscope(tmp_path: Path) -> None:
    folder = write_sl(tmp_path / 's', gyro=False)
    with pytest.raises(MissingSensorError, match='no gyroscope.*TotalAcceleration.csv'):
        read_recording([folder])


def test_matlab_accel_only(tmp_path: Path) -> None:
    path = tmp_path / 'acceleration.csv'
    path.write_text('timestamp,X,Y,Z\n1,0,0,9.8\n2,0,0,9.8\n')
    with pytest.raises(MissingSensorError, match='no gyroscope'):
        read_recording([path])


def test_sensorlog_without_gyro_columns(tmp_path: Path) -> None:
    path = tmp_path / 'log.csv'
    path.write_text('accelerometerTimestamp_sinceReboot(s),accelerometerAccelerationX(G),'
                    'accelerometerAccelerationY(G),accelerometerAccelerationZ(G)\n1,0,0,-1\n')
    with pytest.raises(MissingSensorError, match='no gyroscope.*gyroRotationX') as info:
        read_recording([path])
    assert str(info.value).startswith(where(path, 1))


def test_no_overlap(tmp_path: Path) -> None:
    folder = tmp_path / 's'
    folder.mkdir()
    (folder / 'TotalAcceleration.csv').write_text(SL_HEADER + sl_rows(5, 9.81))
    (folder / 'Gyroscope.csv').write_text(SL_HEADER + sl_rows(5, 0.1, t0=1_800_000_000 * 10**9))
    with pytest.raises(InputError, match='do not overlap'):
        read_recording([folder])


# --- folders, zips and several recordings ------------------------------------------------------

def test_folder_with_subfolder_recordings_is_refused(tmp_path: Path) -> None:
    write_sl(tmp_path / 'all' / 'rec_1')
    write_sl(tmp_path / 'all' / 'rec_2')
    with pytest.raises(MultipleRecordingsError) as info:
        read_recording([tmp_path / 'all'])
    msg = str(info.value)
    assert 'rec_1' in msg and 'rec_2' in msg and 'Pass the folder or files of one' in msg
    rec = read_recording([tmp_path / 'all' / 'rec_2'])
    assert len(rec) == 20


def test_folder_with_matlab_pairs_is_refused(tmp_path: Path) -> None:
    for tag in ('A', 'B'):
        (tmp_path / f'acceleration_{tag}.csv').write_text('timestamp,X,Y,Z\n1,0,0,9.8\n')
        (tmp_path / f'gyroscope_{tag}.csv').write_text('timestamp,X,Y,Z\n1,0,0,0.1\n')
    with pytest.raises(MultipleRecordingsError) as info:
        read_recording([tmp_path])
    msg = str(info.value)
    assert 'A: acceleration_A.csv + gyroscope_A.csv' in msg
    assert 'B: acceleration_B.csv + gyroscope_B.csv' in msg


def test_two_phyphox_gyroscopes_are_refused(tmp_path: Path) -> None:
    folder = write_ph(tmp_path / 'p')
    (folder / 'Gyroscope2.csv').write_text(PH_GYR + ph_rows(5, 0.1))
    with pytest.raises(MultipleRecordingsError, match='2 gyroscope exports'):
        read_recording([folder])


def test_mixed_apps_are_refused(tmp_path: Path) -> None:
    write_sl(tmp_path)
    (tmp_path / 'Accelerometer.csv').write_text(PH_ACC + ph_rows(5, 9.81))
    with pytest.raises(MultipleRecordingsError, match='several apps'):
        read_recording([tmp_path])


def test_zip_of_phyphox_export_with_meta(tmp_path: Path) -> None:
    archive = tmp_path / 'exp.zip'
    meta = ('"event","experiment time","system time","system time text"\n'
            '"START",0.000000000000000E0,1.700000000500000E9,"2023-11-14 22:13:20.500 UTC"\n')
    with zipfile.ZipFile(archive, 'w') as zf:
        zf.writestr('Accelerometer.csv', PH_ACC + ph_rows(20, 9.81))
        zf.writestr('Gyroscope.csv', PH_GYR + ph_rows(20, 0.1))
        zf.writestr('meta/time.csv', meta)
        zf.writestr('__MACOSX/._Gyroscope.csv', 'junk')
    rec = read_recording([archive])
    assert rec.stamp_ns[0] == 1_700_000_000_500_000_000
    assert 'exp.zip/meta/time.csv' in rec.time_base
    assert detect_format([archive]) == 'phyphox'


def test_zip_bad_cell_names_member(tmp_path: Path) -> None:
    archive = tmp_path / 'exp.zip'
    with zipfile.ZipFile(archive, 'w') as zf:
        zf.writestr('Accelerometer.csv', PH_ACC + ph_rows(3, 9.81) + '0.05,x,0,0\n')
        zf.writestr('Gyroscope.csv', PH_GYR + ph_rows(20, 0.1))
    with pytest.raises(InputError) as info:
        read_recording([archive])
    assert str(info.value).startswith(f'{archive}/Accelerometer.csv:5: ')


def test_unrecognised_files_in_folder_are_ignored_with_a_note(tmp_path: Path) -> None:
    folder = write_ph(tmp_path / 'p')
    (folder / 'reference.csv').write_text('speed,deg_per_s\n1,2\n')
    rec = read_recording([folder])
    assert any('reference.csv' in n for n in rec.notes)


def test_bom_is_ignored(tmp_path: Path) -> None:
    folder = write_ph(tmp_path / 'p')
    (folder / 'Gyroscope.csv').write_bytes(b'\xef\xbb\xbf' + (PH_GYR + ph_rows(20, 0.1)).encode())
    assert detect_format([folder]) == 'phyphox'
    assert len(read_recording([folder])) == 20


def test_progress_reports_bytes(tmp_path: Path) -> None:
    folder = write_ph(tmp_path / 'p')
    calls: list[tuple[int, int]] = []
    read_recording([folder], progress=lambda done, total: calls.append((done, total)))
    sizes = [(folder / n).stat().st_size for n in ('Accelerometer.csv', 'Gyroscope.csv')]
    total = sum(sizes)
    # After each file, then the end.
    assert calls == [(sizes[0], total), (total, total), (total, total)]
    assert all(t == total for _, t in calls)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    assert calls[-1] == (total, total)
