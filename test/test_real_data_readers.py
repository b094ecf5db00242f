"""
The phone CSV readers over the real recordings described in the real-data README.

The recordings have no license, so they are never copied into the project: this module reads
them in place from ``$IMU_PLANAR_ODOM_REAL_DATA`` and is skipped when it is unset. The expected
rates, durations and angles are the README's.
"""

from __future__ import annotations

import os
from pathlib import Path

from imu_planar_odom.io.errors import MissingSensorError, MultipleRecordingsError
from imu_planar_odom.io.phone_csv import detect_format, read_recording
from imu_planar_odom.io.recording import ImuRecording
import numpy as np
import pytest

if not os.environ.get('IMU_PLANAR_ODOM_REAL_DATA'):
    pytest.skip('IMU_PLANAR_ODOM_REAL_DATA is not set', allow_module_level=True)

ROOT = Path(os.environ['IMU_PLANAR_ODOM_REAL_DATA'])
pytestmark = pytest.mark.realdata

MATLAB_PAIRS = {
    'matlab_table_wintersteiger': [(f'acceleration_{k}.csv', f'gyroscope_{k}.csv')
                                   for k in ('1', '8', 'Kreis', 'L', 'L1', 'Linie', 'Lneu')],
    'matlab_table_musser': [(f'acceleration_{k}.csv', f'gyroscope_{k}.csv')
                            for k in ('forback', 'circular')],
    'matlab_table_haumer': [(f'{k}_acceleration.csv', f'{k}_gyroscope.csv')
                            for k in ('haumer', 'horizontal', 'kreis')],
}
MATLAB_RATE = {'matlab_table_wintersteiger': 100.0, 'matlab_table_musser': 50.0,
               'matlab_table_haumer': 125.0}
MATLAB_DURATION = {'matlab_table_wintersteiger': (6.0, 24.0), 'matlab_table_musser': (12.5, 21.0),
                   'matlab_table_haumer': (6.5, 17.5)}


def folder(name: str) -> Path:
    """Return a README folder, skipping the test when it is absent."""
    path = ROOT / name
    if not path.is_dir():
        pytest.skip(f'{path} is missing')
    return path


def rest_mean(rec: ImuRecording, start_s: float, end_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the mean accel (m/s²) and gyro (rad/s) over [start_s, end_s] from the start."""
    t = (rec.stamp_ns - rec.stamp_ns[0]) * 1e-9
    m = (t >= start_s) & (t <= end_s)
    assert m.sum() >= 10
    return rec.accel[m].mean(axis=0), rec.gyro[m].mean(axis=0)


def yaw_deg(rec: ImuRecording) -> tuple[np.ndarray, np.ndarray]:
    """Return (t in s, integrated gyro z in degrees, trapezoidal)."""
    t = (rec.stamp_ns - rec.stamp_ns[0]) * 1e-9
    inc = np.diff(t) * 0.5 * (rec.gyro[1:, 2] + rec.gyro[:-1, 2])
    return t, np.degrees(np.concatenate([[0.0], np.cumsum(inc)]))


def check_common(rec: ImuRecording, fmt: str) -> None:
    """Assert the invariants every reader promises."""
    assert rec.source_format == fmt
    assert np.all(np.diff(rec.stamp_ns) > 0)
    assert np.isfinite(rec.accel).all() and np.isfinite(rec.gyro).all()
    assert rec.time_base


def test_sensorlogger_fullyaw() -> None:
    rec = read_recording([folder('sensorlogger_fullyaw')])
    check_common(rec, 'sensorlogger')
    assert rec.rate_hz == pytest.approx(53.0, abs=1.5)
    assert rec.duration_s == pytest.approx(49.7, abs=0.5)
    assert len(rec) == pytest.approx(2633, abs=10)
    assert any(s.endswith('TotalAcceleration.csv') for s in rec.sources)
    acc, _ = rest_mean(rec, 0.0, 1.5)
    assert acc[2] == pytest.approx(9.8, abs=0.2)
    np.testing.assert_allclose(acc, [0.93, -0.28, 9.85], atol=0.1)
    t, yaw = yaw_deg(rec)
    i = int(np.argmin(yaw))
    assert yaw[i] == pytest.approx(-363.0, abs=15.0)
    assert t[i] == pytest.approx(30.0, abs=3.0)
    assert yaw[-1] == pytest.approx(2.3, abs=15.0)


def test_phyphox_turntable_is_gyroscope_only() -> None:
    path = folder('phyphox_turntable_gyro')
    with pytest.raises(MissingSensorError, match='no accelerometer'):
        read_recording([path])
    for f in sorted(path.glob('day_*.csv')):
        with pytest.raises(MissingSensorError, match='Gyroscope z'):
            read_recording([f])
    with pytest.raises(MissingSensorError):
        read_recording([path / 'day_2_cw_10.csv', path / 'meta_time_day_2_cw_10.csv'])


def test_trobb20_l_path_uses_the_accelerometer_with_g() -> None:
    rec = read_recording([folder('trobb20_L_path')])
    check_common(rec, 'phyphox')
    assert any(s.endswith('Accelerometer.csv') for s in rec.sources)
    assert not any(s.endswith('Raw.csv') for s in rec.sources)
    assert any('Raw.csv' in n and 'linear' in n for n in rec.notes)
    assert rec.rate_hz == pytest.approx(99.5, abs=1.0)
    assert rec.duration_s == pytest.approx(4.8, abs=0.1)
    acc, _ = rest_mean(rec, 0.0, 0.35)
    assert acc[2] == pytest.approx(9.72, abs=0.15)
    t, yaw = yaw_deg(rec)
    turn = np.interp(3.4, t, yaw) - np.interp(0.8, t, yaw)
    assert turn == pytest.approx(-93.4, abs=5.0)


def test_phyphox_table_line_auschev() -> None:
    rec = read_recording([folder('phyphox_table_line_auschev')])
    check_common(rec, 'phyphox')
    assert rec.rate_hz == pytest.approx(99.3, abs=1.0)
    assert rec.duration_s == pytest.approx(6.3, abs=0.1)
    acc, gyro = rest_mean(rec, 0.0, 2.0)
    assert acc[2] == pytest.approx(9.8, abs=0.2)
    assert np.abs(gyro).max() < 0.01
    assert 'modification time' in rec.time_base


def test_matlab_rectangle_hinterkoerner_timetable_strings() -> None:
    rec = read_recording([folder('matlab_rectangle_hinterkoerner')])
    check_common(rec, 'matlab')
    assert 'no time zone' in rec.time_base and 'UTC' in rec.time_base
    assert rec.rate_hz == pytest.approx(125.0, rel=0.03)
    assert rec.duration_s == pytest.approx(9.2, abs=0.2)
    acc, _ = rest_mean(rec, 0.0, 1.0)
    assert acc[2] == pytest.approx(9.8, abs=0.3)
    _, yaw = yaw_deg(rec)
    assert yaw[-1] == pytest.approx(-1.3, abs=3.0)


@pytest.mark.parametrize('name', sorted(MATLAB_PAIRS))
def test_matlab_folders_hold_several_recordings(name: str) -> None:
    path = folder(name)
    with pytest.raises(MultipleRecordingsError) as info:
        read_recording([path])
    for acc, gyro in MATLAB_PAIRS[name]:
        assert f'{acc} + {gyro}' in str(info.value)


@pytest.mark.parametrize('name,pair', [(n, p) for n, ps in sorted(MATLAB_PAIRS.items())
                                       for p in ps])
def test_matlab_pairs_read(name: str, pair: tuple[str, str]) -> None:
    path = folder(name)
    rec = read_recording([path / pair[0], path / pair[1]])
    check_common(rec, 'matlab')
    assert rec.rate_hz == pytest.approx(MATLAB_RATE[name], rel=0.02)
    lo, hi = MATLAB_DURATION[name]
    assert lo <= rec.duration_s <= hi
    acc, gyro = rest_mean(rec, 0.0, 0.5)
    assert acc[2] == pytest.approx(9.8, abs=0.2)
    if name == 'matlab_table_wintersteiger':
        assert gyro[0] == pytest.approx(0.0079, abs=0.001)


def test_sensorlogger_table_igor() -> None:
    path = folder('sensorlogger_table_igor')
    with pytest.raises(MultipleRecordingsError) as info:
        read_recording([path])
    assert 'rec_1' in str(info.value) and 'rec_bom' in str(info.value)
    rec = read_recording([path / 'rec_1'])
    check_common(rec, 'sensorlogger')
    assert rec.rate_hz == pytest.approx(62.5, abs=0.5)
    assert rec.duration_s == pytest.approx(57.0, abs=0.5)
    acc, gyro = rest_mean(rec, 0.0, 20.0)
    np.testing.assert_allclose(acc, [0.04, 0.12, 9.78], atol=0.03)
    assert np.abs(gyro).max() < 0.005
    bom = read_recording([path / 'rec_bom'])
    check_common(bom, 'sensorlogger')
    assert bom.rate_hz == pytest.approx(62.5, abs=0.5)
    assert bom.duration_s == pytest.approx(8.0, abs=0.5)
    acc, _ = rest_mean(bom, 1.6, 2.9)
    assert acc[2] == pytest.approx(9.8, abs=0.2)


@pytest.mark.parametrize('name,fmt', [('sensorlogger_fullyaw', 'sensorlogger'),
                                      ('trobb20_L_path', 'phyphox'),
                                      ('phyphox_table_line_auschev', 'phyphox'),
                                      ('matlab_rectangle_hinterkoerner', 'matlab')])
def test_detect_format(name: str, fmt: str) -> None:
    assert detect_format([folder(name)]) == fmt
