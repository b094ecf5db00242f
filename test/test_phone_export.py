"""Phone-app exports written from arrays and read back with the project's phone readers."""

from __future__ import annotations

from pathlib import Path
import re

from imu_planar_odom.io import phone_export
from imu_planar_odom.io.errors import OutputError
from imu_planar_odom.io.phone_csv import read_recording
from imu_planar_odom.io.phone_export import EXPORT_FORMATS, PhoneExport, write_phone_export
import numpy as np
import pytest

G = 9.80665
START_NS = 1_700_000_000_500_000_000  # 2023-11-14 22:13:20.500 UTC
PHYPHOX_NUMBER = re.compile(r'^-?\d\.\d{9}E-?\d+$')


def streams(seed: int = 7, n_acc: int = 600, n_gyro: int = 603) -> tuple[np.ndarray, ...]:
    """
    Return synthetic face-up streams on two clocks: (accel_ns, accel, gyro_ns, gyro).

    The accelerometer runs at 100 Hz from start + 3.17 ms, the gyroscope at 98 Hz from start +
    7.5 ms with another length; accel in m/s² (+g on z), gyro in rad/s, both with noise.
    """
    rng = np.random.default_rng(seed)
    accel_ns = START_NS + 3_170_000 + np.arange(n_acc, dtype=np.int64) * 10_000_000
    accel_ns += rng.integers(-200_000, 200_000, n_acc)
    gyro_ns = START_NS + 7_500_000 + np.round(np.arange(n_gyro) * 1e9 / 98.0).astype(np.int64)
    t = (accel_ns - START_NS) * 1e-9
    accel = np.column_stack([0.3 * np.sin(t), -0.2 * np.cos(0.5 * t), G + 0.1 * np.sin(2 * t)])
    accel += rng.normal(0.0, 0.02, accel.shape)
    tg = (gyro_ns - START_NS) * 1e-9
    gyro = np.column_stack([0.01 * np.cos(tg), -0.02 * np.sin(tg), 0.5 * np.sin(0.3 * tg)])
    gyro += rng.normal(0.0, 1e-3, gyro.shape)
    return accel_ns, accel, gyro_ns, gyro


def export(fmt: str, folder: Path, force: bool = False, **kw: np.ndarray) -> PhoneExport:
    """Write the synthetic streams (or those given) as ``fmt`` into ``folder``."""
    accel_ns, accel, gyro_ns, gyro = streams()
    args = {'accel_ns': accel_ns, 'accel': accel, 'gyro_ns': gyro_ns, 'gyro': gyro}
    args.update(kw)
    return write_phone_export(fmt, folder, START_NS, force=force, **args)


def first_line(path: Path) -> str:
    """Return the first line of a file, without its line end."""
    return path.read_bytes().split(b'\n', 1)[0].decode('utf-8')


def interp(stamp_ns: np.ndarray, at_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Return ``values`` (N, 3) on ``stamp_ns`` linearly interpolated at ``at_ns``."""
    t0 = int(stamp_ns[0])
    src, dst = (stamp_ns - t0).astype(np.float64), (at_ns - t0).astype(np.float64)
    return np.column_stack([np.interp(dst, src, values[:, k]) for k in range(3)])


@pytest.mark.parametrize('fmt', EXPORT_FORMATS)
def test_round_trip_through_read_recording(tmp_path: Path, fmt: str) -> None:
    accel_ns, accel, gyro_ns, gyro = streams()
    out = write_phone_export(fmt, tmp_path / 'rec', START_NS, accel_ns, accel, gyro_ns, gyro)
    assert out.folder == tmp_path / 'rec'
    assert all((out.folder / f).is_file() for f in out.files)
    assert out.accel_stamp_ns.dtype == np.int64 and out.gyro_stamp_ns.dtype == np.int64
    assert out.accel_stamp_ns.shape == accel_ns.shape
    assert out.gyro_stamp_ns.shape == gyro_ns.shape
    rec = read_recording([out.folder])
    assert rec.source_format == fmt
    a_ns, g_ns = out.accel_stamp_ns, out.gyro_stamp_ns
    inside = (g_ns >= a_ns[0]) & (g_ns <= a_ns[-1])
    assert 0 < inside.sum() < g_ns.size  # the gyro starts later and ends later
    np.testing.assert_array_equal(rec.stamp_ns, g_ns[inside])
    if fmt == 'phyphox':
        # 10 significant digits in the text; the anchor is good to about a microsecond.
        assert np.abs(a_ns - accel_ns).max() < 2_000
        assert np.abs(g_ns - gyro_ns).max() < 2_000
        np.testing.assert_allclose(rec.gyro, gyro[inside], rtol=1e-9, atol=0)
        np.testing.assert_allclose(rec.accel, interp(a_ns, rec.stamp_ns, accel), rtol=1e-9,
                                   atol=1e-9 * np.abs(accel).max())
        assert 'START' in rec.time_base
        assert out.files == ('Accelerometer.csv', 'Gyroscope.csv', 'meta/time.csv',
                             'meta/device.csv')
    else:
        np.testing.assert_array_equal(a_ns, accel_ns)
        np.testing.assert_array_equal(g_ns, gyro_ns)
        as32 = accel.astype(np.float32).astype(np.float64)
        np.testing.assert_array_equal(rec.gyro, gyro[inside].astype(np.float32))
        np.testing.assert_allclose(rec.accel, interp(a_ns, rec.stamp_ns, as32), rtol=1e-12)
        np.testing.assert_allclose(rec.accel, interp(a_ns, rec.stamp_ns, accel), rtol=1e-6)
        assert any('platform android' in n for n in rec.notes)
        assert any('TotalAcceleration.csv' in s for s in rec.sources)
        assert set(out.files) == {'TotalAcceleration.csv', 'Accelerometer.csv', 'Gravity.csv',
                                  'Gyroscope.csv', 'Metadata.csv'}


def test_sensorlogger_linear_plus_gravity_is_total(tmp_path: Path) -> None:
    out = export('sensorlogger', tmp_path / 'rec')
    (out.folder / 'TotalAcceleration.csv').unlink()
    rec = read_recording([out.folder])
    _, accel, _, _ = streams()
    inside = (out.gyro_stamp_ns >= out.accel_stamp_ns[0]) & \
        (out.gyro_stamp_ns <= out.accel_stamp_ns[-1])
    np.testing.assert_array_equal(rec.stamp_ns, out.gyro_stamp_ns[inside])
    np.testing.assert_allclose(rec.accel, interp(out.accel_stamp_ns, rec.stamp_ns, accel),
                               atol=1e-5)
    assert any('Gravity.csv' in n for n in rec.notes)


def test_phyphox_headers_and_numbers(tmp_path: Path) -> None:
    accel_ns = START_NS + np.array([3_178_875, 13_248_875, 23_318_875], dtype=np.int64)
    accel = np.array([[3.178875020e-3, 9.849667511, 12.34], [0.0, -2.090125345e-4, -1.5],
                      [0.1365161133, 0.2402503967, 9.849667511]])
    out = export('phyphox', tmp_path / 'rec', accel_ns=accel_ns, accel=accel)
    folder = out.folder
    assert first_line(folder / 'Accelerometer.csv') == \
        '"Time (s)","X (m/s^2)","Y (m/s^2)","Z (m/s^2)"'
    assert first_line(folder / 'Gyroscope.csv') == \
        '"Time (s)","X (rad/s)","Y (rad/s)","Z (rad/s)"'
    assert first_line(folder / 'meta' / 'time.csv') == \
        '"event","experiment time","system time","system time text"'
    assert first_line(folder / 'meta' / 'device.csv') == '"property","value"'
    lines = (folder / 'Accelerometer.csv').read_text().split('\n')
    assert lines[1] == '3.178875000E-3,3.178875020E-3,9.849667511E0,1.234000000E1'
    assert lines[2] == '1.324887500E-2,0.000000000E0,-2.090125345E-4,-1.500000000E0'
    assert len(lines) == 4  # no newline after the last row, as phyphox writes it
    for line in lines[1:] + (folder / 'Gyroscope.csv').read_text().split('\n')[1:]:
        for cell in line.split(','):
            assert PHYPHOX_NUMBER.match(cell), cell
    meta = (folder / 'meta' / 'time.csv').read_text().splitlines()
    assert meta[1] == ('"START",0.000000000000000E0,1.700000000500000E9,'
                       '"2023-11-14 22:13:20.500 UTC+00:00"')
    assert meta[2].startswith('"PAUSE",')
    end_s = (max(int(accel_ns[-1]), int(out.gyro_stamp_ns[-1])) - START_NS) * 1e-9
    assert float(meta[2].split(',')[1]) == pytest.approx(end_s, abs=1e-9)
    device = dict(line.replace('"', '').split(',')
                  for line in (folder / 'meta' / 'device.csv').read_text().splitlines()[1:])
    assert device['deviceModel'] == 'imu_planar_odom simulate'
    np.testing.assert_array_equal(out.accel_stamp_ns, accel_ns)


def test_sensorlogger_headers_and_numbers(tmp_path: Path) -> None:
    accel_ns, accel, gyro_ns, gyro = streams()
    out = export('sensorlogger', tmp_path / 'rec')
    folder = out.folder
    for name in ('TotalAcceleration.csv', 'Accelerometer.csv', 'Gravity.csv', 'Gyroscope.csv'):
        assert first_line(folder / name) == 'time,seconds_elapsed,z,y,x'
    assert first_line(folder / 'Metadata.csv') == (
        'version,device name,recording epoch time,recording time,recording timezone,platform,'
        'appVersion,device id,sensors,sampleRateMs,standardisation')
    meta = (folder / 'Metadata.csv').read_text().split('\n')[1].split(',')
    assert meta[:6] == ['3', 'imu_planar_odom simulate', '1700000000500', '2023-11-14_22-13-20',
                        'UTC', 'android']
    assert meta[8:] == ['Accelerometer|Gravity|Gyroscope|TotalAcceleration', '10|10|10|10',
                        'false']
    row = (folder / 'TotalAcceleration.csv').read_text().split('\n')[1].split(',')
    assert row[0] == str(int(accel_ns[0]))
    assert row[1] == repr((int(accel_ns[0]) - START_NS) / 1e9)
    assert row[2:] == [repr(float(np.float32(v))) for v in accel[0, ::-1]]
    gravity = (folder / 'Gravity.csv').read_text().split('\n')[1].split(',')
    assert gravity[2:] == [repr(float(np.float32(G))), '0.0', '0.0']
    linear = (folder / 'Accelerometer.csv').read_text().split('\n')[1].split(',')
    assert float(linear[2]) == pytest.approx(accel[0, 2] - G, abs=1e-6)


def test_existing_folder_refused_then_replaced_with_force(tmp_path: Path) -> None:
    folder = tmp_path / 'rec'
    export('phyphox', folder)
    before = (folder / 'Accelerometer.csv').read_bytes()
    with pytest.raises(OutputError, match='already exists'):
        export('sensorlogger', folder)
    assert (folder / 'Accelerometer.csv').read_bytes() == before
    out = export('sensorlogger', folder, force=True)
    assert sorted(p.name for p in folder.iterdir()) == sorted(out.files)
    assert not (folder / 'meta').exists()
    assert read_recording([folder]).source_format == 'sensorlogger'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['rec']  # no staging left over


def test_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = phone_export._write_text

    def failing(path: Path, text: str) -> None:
        calls.append(path)
        if len(calls) == 2:
            raise OSError('disk full (simulated)')
        real(path, text)

    monkeypatch.setattr(phone_export, '_write_text', failing)
    with pytest.raises(OSError, match='simulated'):
        export('phyphox', tmp_path / 'rec')
    assert list(tmp_path.iterdir()) == []


def bad_cases() -> list[tuple[str, dict, str]]:
    """Return (id, overriding arguments, message pattern) for invalid calls."""
    accel_ns, accel, gyro_ns, gyro = streams()
    back = gyro_ns.copy()
    back[5] = back[4]
    nan = gyro.copy()
    nan[3, 1] = np.nan
    return [
        ('fmt', {'fmt': 'csv'}, "unknown export format 'csv'"),
        ('accel shape', {'accel': accel[:, :2]}, r'accel must have shape \(600, 3\).*\(600, 2\)'),
        ('accel length', {'accel': accel[:-1]}, r'\(600, 3\).*\(599, 3\)'),
        ('ns shape', {'accel_ns': accel_ns.reshape(-1, 2)}, r'accel_ns must have shape \(N,\)'),
        ('ns float', {'gyro_ns': gyro_ns.astype(np.float64)}, 'integer.*float64'),
        ('not increasing', {'gyro_ns': back}, rf'gyro_ns\[5\] = {int(back[5])} ns after'),
        ('before start', {'accel_ns': accel_ns - 10_000_000},
         rf'accel_ns\[0\] = {int(accel_ns[0]) - 10_000_000} ns is before start_ns'),
        ('nan', {'gyro': nan}, r'gyro\[3, 1\] = nan rad/s'),
        ('inf', {'accel': np.where(accel > 9, np.inf, accel)}, r'accel\[0, 2\] = inf'),
        ('start', {'start_ns': 1.7e18}, 'start_ns must be an integer.*1.7e'),
    ]


@pytest.mark.parametrize('fmt_default', EXPORT_FORMATS)
@pytest.mark.parametrize('case,override,pattern', bad_cases(), ids=[c[0] for c in bad_cases()])
def test_bad_arguments(tmp_path: Path, fmt_default: str, case: str, override: dict,
                       pattern: str) -> None:
    accel_ns, accel, gyro_ns, gyro = streams()
    args = {'fmt': fmt_default, 'folder': tmp_path / 'rec', 'start_ns': START_NS,
            'accel_ns': accel_ns, 'accel': accel, 'gyro_ns': gyro_ns, 'gyro': gyro}
    args.update(override)
    with pytest.raises(ValueError, match=pattern):
        write_phone_export(**args)
    assert not (tmp_path / 'rec').exists()


def test_sensorlogger_refuses_values_beyond_float32(tmp_path: Path) -> None:
    _, _, _, gyro = streams()
    gyro = gyro.copy()
    gyro[2, 0] = 1e39
    with pytest.raises(ValueError, match=r'gyro\[2, 0\] = 1e\+39 rad/s does not fit'):
        export('sensorlogger', tmp_path / 'rec', gyro=gyro)
