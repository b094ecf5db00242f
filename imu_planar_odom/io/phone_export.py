"""
Write a phone-app CSV export folder from arrays, as the app writes it, for the phone readers.

:func:`write_phone_export` writes phyphox or Sensor Logger (:data:`EXPORT_FORMATS`), staged,
and returns the stamps the readers will compute from the text (:class:`PhoneExport`). The
files: docs/recordings.md, *Exports written by simulate*.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from decimal import Decimal
from pathlib import Path

from imu_planar_odom.io.errors import OptionError
from imu_planar_odom.io.phone_csv.options import STANDARD_GRAVITY
from imu_planar_odom.io.signals_and_staging import atomic_output_dir
import numpy as np

#: The apps :func:`write_phone_export` writes.
EXPORT_FORMATS: tuple[str, ...] = ('phyphox', 'sensorlogger')

#: The device named in the metadata of every export.
DEVICE_NAME = 'imu_planar_odom simulate'

#: phyphox ``meta/device.csv`` rows, as in a real export (the version fields are phyphox's
#: file format, the device fields name this package; the app's own version is left empty).
PHYPHOX_DEVICE: tuple[tuple[str, str], ...] = (
    ('version', ''), ('build', ''), ('fileFormat', '1.18'), ('deviceModel', DEVICE_NAME),
    ('deviceBrand', 'imu_planar_odom'), ('deviceBoard', ''),
    ('deviceManufacturer', 'imu_planar_odom'), ('deviceBaseOS', ''), ('deviceCodename', ''),
    ('deviceRelease', ''), ('depthFrontSensor', '0'), ('depthFrontResolution', ''),
    ('depthFrontRate', ''), ('depthBackSensor', '0'), ('depthBackResolution', ''),
    ('depthBackRate', ''))

#: Sensor Logger ``Metadata.csv`` header (Android, version 3).
SENSORLOGGER_META_HEADER = ('version,device name,recording epoch time,recording time,'
                            'recording timezone,platform,appVersion,device id,sensors,'
                            'sampleRateMs,standardisation')

#: Sensor Logger app version and a fixed, obviously fake device id.
SENSORLOGGER_VERSION = '1.43.3'
SENSORLOGGER_DEVICE_ID = '00000000-0000-4000-8000-000000000000'

_PHYPHOX_ACCEL = '"Time (s)","X (m/s^2)","Y (m/s^2)","Z (m/s^2)"'
_PHYPHOX_GYRO = '"Time (s)","X (rad/s)","Y (rad/s)","Z (rad/s)"'
_PHYPHOX_TIME = '"event","experiment time","system time","system time text"'
_SENSORLOGGER_HEADER = 'time,seconds_elapsed,z,y,x'
_FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class PhoneExport:
    """
    What was written, and the stamps the readers will see.

    :param folder: the export folder.
    :param files: the files written, relative to ``folder`` (``/``-separated), e.g.
        ``('Accelerometer.csv', 'Gyroscope.csv', 'meta/time.csv', 'meta/device.csv')``.
    :param accel_stamp_ns: int64, shape (N,): UTC epoch ns of each accelerometer row as
        :func:`~imu_planar_odom.io.phone_csv.read_recording` computes it from the text
        (phyphox: anchor + rounded relative time; Sensor Logger: the ``time`` written).
    :param gyro_stamp_ns: int64, shape (M,): the same for the gyroscope rows.
    """

    folder: Path
    files: tuple[str, ...]
    accel_stamp_ns: np.ndarray
    gyro_stamp_ns: np.ndarray


# --- argument checks ---------------------------------------------------------------------------

def _check_stamps(name: str, stamp_ns: np.ndarray, start_ns: int) -> np.ndarray:
    """Return ``stamp_ns`` as int64 (N,) after checking it is strictly increasing, >= start."""
    arr = np.asarray(stamp_ns)
    if arr.ndim != 1 or arr.shape[0] == 0:
        raise OptionError(f'{name} must have shape (N,) with N >= 1, got shape {arr.shape}')
    if not np.issubdtype(arr.dtype, np.integer):
        raise OptionError(f'{name} must be integer UTC epoch ns (int64), got dtype {arr.dtype}')
    arr = arr.astype(np.int64)
    back = np.flatnonzero(np.diff(arr) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise OptionError(f'{name} must be strictly increasing: {name}[{i}] = {int(arr[i])} ns '
                          f'after {name}[{i - 1}] = {int(arr[i - 1])} ns')
    if int(arr[0]) < start_ns:
        raise OptionError(f'{name}[0] = {int(arr[0])} ns is before start_ns = {start_ns} ns: '
                          'every sample must be at or after the recording start')
    return arr


def _check_values(name: str, values: np.ndarray, n: int, stamps: str, unit: str) -> np.ndarray:
    """Return ``values`` as float64 (n, 3) after checking its shape and that it is finite."""
    arr = np.asarray(values)
    if arr.shape != (n, 3):
        raise OptionError(f'{name} must have shape ({n}, 3) to match {stamps}, got shape '
                          f'{arr.shape}')
    try:
        arr = arr.astype(np.float64)
    except (TypeError, ValueError) as err:
        raise OptionError(f'{name} must be numbers ({unit}), got dtype {arr.dtype}') from err
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        i, k = (int(j) for j in bad[0])
        raise OptionError(f'{name}[{i}, {k}] = {float(arr[i, k])!r} {unit}: expected finite '
                          'values')
    return arr


def _check_start(start_ns: int) -> int:
    """Return ``start_ns`` as an int after checking it is an integer epoch time."""
    if isinstance(start_ns, bool) or not isinstance(start_ns, (int, np.integer)):
        raise OptionError(f'start_ns must be an integer (UTC epoch ns), got {start_ns!r}')
    if int(start_ns) < 0:
        raise OptionError(f'start_ns = {int(start_ns)} ns is before 1970: expected UTC epoch ns')
    return int(start_ns)


# --- number formats ---------------------------------------------------------------------------

def _java_e(text: str) -> str:
    """Return Python's ``3.1E-03`` / ``1.2E+01`` as phyphox writes them: ``3.1E-3``, ``1.2E1``."""
    mantissa, _, exponent = text.partition('E')
    return f'{mantissa}E{int(exponent)}'


def _phyphox_numbers(values: np.ndarray) -> list[str]:
    """Return each value as phyphox writes it, e.g. ``9.849667511E0`` (9 decimals)."""
    return [_java_e(f'{v:.9E}') for v in (np.asarray(values, dtype=np.float64) + 0.0).tolist()]


def _phyphox_seconds(ns: int) -> str:
    """Return ``ns`` nanoseconds as s in meta/time.csv style, e.g. ``1.700000000500000E9``."""
    if ns == 0:
        return _java_e(f'{0.0:.15E}')
    return _java_e(f'{Decimal(ns).scaleb(-9):.15E}')


def _utc(ns: int) -> datetime:
    """Return UTC epoch ns as an aware UTC datetime, truncated to the microsecond."""
    return datetime.fromtimestamp(ns // 1_000_000_000, tz=timezone.utc).replace(
        microsecond=(ns % 1_000_000_000) // 1000)


def _phyphox_clock_text(ns: int) -> str:
    """Return a system time text like ``2023-11-14 22:13:20.500 UTC+00:00`` (ms truncated)."""
    dt = _utc(ns)
    return dt.strftime('%Y-%m-%d %H:%M:%S') + f'.{dt.microsecond // 1000:03d} UTC+00:00'


def _sensorlogger_numbers(values: np.ndarray) -> list[str]:
    """Return float32 values in shortest repr, as Sensor Logger writes them."""
    return [repr(v) for v in values.astype(np.float32).astype(np.float64).tolist()]


# --- writers ----------------------------------------------------------------------------------

def _write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8 with LF line ends, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', encoding='utf-8', newline='\n') as f:
        f.write(text)


def _phyphox_table(header: str, times: list[str], values: np.ndarray) -> str:
    """Return a phyphox sensor file: header and rows, no newline after the last row."""
    cols = [times] + [_phyphox_numbers(values[:, k]) for k in range(3)]
    return header + '\n' + '\n'.join(','.join(row) for row in zip(*cols))


def _phyphox(start_ns: int, accel_ns: np.ndarray, accel: np.ndarray, gyro_ns: np.ndarray,
             gyro: np.ndarray) -> tuple[dict[str, str], np.ndarray, np.ndarray]:
    """Return the phyphox files (relative path -> text) and the stamps the reader computes."""
    start_text = _phyphox_seconds(start_ns)
    start_exp = _phyphox_seconds(0)
    # phyphox.py: anchor = round(system s * 1e9) - round(experiment s * 1e9) of the START row.
    anchor = int(round(float(start_text) * 1e9)) - int(round(float(start_exp) * 1e9))
    out: dict[str, str] = {}
    stamps = []
    for name, header, ns, values in (('Accelerometer.csv', _PHYPHOX_ACCEL, accel_ns, accel),
                                     ('Gyroscope.csv', _PHYPHOX_GYRO, gyro_ns, gyro)):
        times = _phyphox_numbers((ns - start_ns).astype(np.float64) / 1e9)
        # phyphox.py: stamp = anchor + round(float(text) * 1e9), parsed as read_columns does.
        stamp = anchor + np.round(np.array(times, dtype=np.float64) * 1e9).astype(np.int64)
        back = np.flatnonzero(np.diff(stamp) <= 0)
        if back.size:
            i = int(back[0]) + 1
            raise OptionError(f'{name}: rows {i - 1} and {i} ({times[i - 1]} s, {times[i]} s) do '
                              "not stay strictly increasing at phyphox's 10 significant digits; "
                              'the recording is too long for its sample spacing')
        out[name] = _phyphox_table(header, times, values)
        stamps.append(stamp)
    end_ns = max(int(accel_ns[-1]), int(gyro_ns[-1]))
    rows = [_PHYPHOX_TIME,
            f'"START",{start_exp},{start_text},"{_phyphox_clock_text(start_ns)}"',
            f'"PAUSE",{_phyphox_seconds(end_ns - start_ns)},{_phyphox_seconds(end_ns)},'
            f'"{_phyphox_clock_text(end_ns)}"']
    out['meta/time.csv'] = '\n'.join(rows) + '\n'
    device = ['"property","value"'] + [f'"{k}","{v}"' for k, v in PHYPHOX_DEVICE]
    out['meta/device.csv'] = '\n'.join(device) + '\n'
    return out, stamps[0], stamps[1]


def _sensorlogger_table(start_ns: int, stamp_ns: np.ndarray, values: np.ndarray) -> str:
    """Return a Sensor Logger sensor file ``time,seconds_elapsed,z,y,x`` with a final newline."""
    elapsed = [repr(v) for v in ((stamp_ns - start_ns).astype(np.float64) / 1e9).tolist()]
    cols = [[str(t) for t in stamp_ns.tolist()], elapsed] + [
        _sensorlogger_numbers(values[:, k]) for k in (2, 1, 0)]
    return _SENSORLOGGER_HEADER + '\n' + ''.join(','.join(row) + '\n' for row in zip(*cols))


def _sensorlogger(start_ns: int, accel_ns: np.ndarray, accel: np.ndarray, gyro_ns: np.ndarray,
                  gyro: np.ndarray) -> tuple[dict[str, str], np.ndarray, np.ndarray]:
    """Return the Sensor Logger files (relative path -> text) and the stamps written."""
    for name, values, unit in (('accel', accel, 'm/s²'), ('gyro', gyro, 'rad/s')):
        big = np.argwhere(np.abs(values) > _FLOAT32_MAX)
        if big.size:
            i, k = (int(j) for j in big[0])
            raise OptionError(f'{name}[{i}, {k}] = {float(values[i, k])!r} {unit} does not fit '
                              'the float32 values Sensor Logger writes')
    gravity = np.tile([0.0, 0.0, STANDARD_GRAVITY], (accel.shape[0], 1))
    start_ms = start_ns // 1_000_000
    meta = [SENSORLOGGER_META_HEADER,
            ','.join(['3', DEVICE_NAME, str(start_ms),
                      _utc(start_ns).strftime('%Y-%m-%d_%H-%M-%S'), 'UTC', 'android',
                      SENSORLOGGER_VERSION, SENSORLOGGER_DEVICE_ID,
                      'Accelerometer|Gravity|Gyroscope|TotalAcceleration', '10|10|10|10',
                      'false'])]
    out = {
        'TotalAcceleration.csv': _sensorlogger_table(start_ns, accel_ns, accel),
        'Accelerometer.csv': _sensorlogger_table(start_ns, accel_ns, accel - gravity),
        'Gravity.csv': _sensorlogger_table(start_ns, accel_ns, gravity),
        'Gyroscope.csv': _sensorlogger_table(start_ns, gyro_ns, gyro),
        'Metadata.csv': '\n'.join(meta),
    }
    return out, accel_ns.copy(), gyro_ns.copy()


def write_phone_export(fmt: str, folder: Path, start_ns: int, accel_ns: np.ndarray,
                       accel: np.ndarray, gyro_ns: np.ndarray, gyro: np.ndarray,
                       force: bool = False) -> PhoneExport:
    """
    Write a phone-app CSV export folder that the phone readers read back.

    Everything is formatted and checked before the folder is touched; the files are then
    written into a staging folder that becomes ``folder`` only when all are written.

    :param fmt: one of :data:`EXPORT_FORMATS`: ``'phyphox'`` or ``'sensorlogger'``.
    :param folder: the export folder to create.
    :param start_ns: UTC epoch ns of the recording start: phyphox experiment time 0 (the
        ``START`` event's system time), Sensor Logger's ``recording epoch time`` (written in
        ms, floored) and the origin of its ``seconds_elapsed``.
    :param accel_ns: int64, shape (N,), strictly increasing UTC epoch ns of each
        accelerometer sample, all >= ``start_ns``.
    :param accel: float64, shape (N, 3): specific force in m/s², phone frame, ROS/Android
        convention (+9.81 on z lying face-up at rest, gravity included).
    :param gyro_ns: int64, shape (M,), strictly increasing UTC epoch ns of each gyroscope
        sample (its own clock; M may differ from N), all >= ``start_ns``.
    :param gyro: float64, shape (M, 3): angular rate in rad/s, phone frame, right-handed.
    :param force: replace an existing ``folder`` instead of refusing it.
    :returns: the files written and the stamps the readers will compute for each row.
    :raises OptionError: (a ValueError) an unknown ``fmt``, a wrong shape or dtype, stamps not
        strictly increasing or before ``start_ns``, or non-finite values.
    :raises OutputError: ``folder`` exists and ``force`` is false, or it cannot be written.
    """
    if fmt not in EXPORT_FORMATS:
        raise OptionError(f'unknown export format {fmt!r}: expected one of '
                          f'{", ".join(EXPORT_FORMATS)}')
    start = _check_start(start_ns)
    a_ns = _check_stamps('accel_ns', accel_ns, start)
    g_ns = _check_stamps('gyro_ns', gyro_ns, start)
    acc = _check_values('accel', accel, a_ns.shape[0], 'accel_ns', 'm/s²')
    gyr = _check_values('gyro', gyro, g_ns.shape[0], 'gyro_ns', 'rad/s')
    build = _phyphox if fmt == 'phyphox' else _sensorlogger
    texts, accel_stamp, gyro_stamp = build(start, a_ns, acc, g_ns, gyr)
    folder = Path(folder)
    with atomic_output_dir(folder, force) as staged:
        for rel, text in texts.items():
            _write_text(staged / rel, text)
    return PhoneExport(folder=folder, files=tuple(texts), accel_stamp_ns=accel_stamp,
                       gyro_stamp_ns=gyro_stamp)
