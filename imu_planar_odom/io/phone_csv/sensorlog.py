"""
SensorLog (iOS; Bernd Thomas): one wide CSV, units in the headers, a since-reboot clock.

See docs/recordings.md, *SensorLog*.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime, timezone
import math
import re

from imu_planar_odom.io.errors import InputError, MissingSensorError, MultipleRecordingsError
from imu_planar_odom.io.phone_csv.cells import (parse_number, shown, to_float_or_nan,
                                                to_reading_or_nan)
from imu_planar_odom.io.phone_csv.dialect import Probe
from imu_planar_odom.io.phone_csv.merge import (Anchor, build_recording, fallback_anchor,
                                                format_utc, make_stream, Stream, to_stamps)
from imu_planar_odom.io.phone_csv.options import ReadOptions, STANDARD_GRAVITY
from imu_planar_odom.io.phone_csv.table import Columns, ProgressMeter, read_columns
from imu_planar_odom.io.recording import ImuRecording, MAX_STAMP_NS
import numpy as np

_NAME_UNIT = re.compile(r'^(?P<name>[^()]+?)\s*\((?P<unit>[^()]*)\)$')

ACCEL_COLUMNS = ('accelerometerTimestamp_sinceReboot', 'accelerometerAccelerationX',
                 'accelerometerAccelerationY', 'accelerometerAccelerationZ')
GYRO_COLUMNS = ('gyroTimestamp_sinceReboot', 'gyroRotationX', 'gyroRotationY', 'gyroRotationZ')
LOGGING_TIME = 'loggingTime'

#: Acceleration unit -> factor to ROS specific force, m/s² (Core Motion's sign flipped).
ACCEL_FACTORS = {'g': -STANDARD_GRAVITY}

#: Rate unit -> factor to rad/s.
GYRO_FACTORS = {'rad/s': 1.0, 'deg/s': math.pi / 180.0}

_TIME_FORMATS = ('%Y-%m-%d %H:%M:%S.%f %z', '%Y-%m-%d %H:%M:%S %z', '%Y-%m-%d %H:%M:%S.%f%z',
                 '%Y-%m-%d %H:%M:%S%z')


def _columns(p: Probe) -> dict[str, list[tuple[int, str]]]:
    """Return lower-case column name -> [(index, unit), ...] for ``name(unit)`` headers."""
    out: dict[str, list[tuple[int, str]]] = {}
    for i, h in enumerate(p.header):
        m = _NAME_UNIT.match(h)
        name, unit = (m['name'], m['unit']) if m else (h, '')
        out.setdefault(name.strip().lower(), []).append((i, unit.strip()))
    return out


def classify(p: Probe) -> str | None:
    """Return ``'data'`` for a SensorLog CSV, else ``None``."""
    names = _columns(p)
    keys = (ACCEL_COLUMNS[0], GYRO_COLUMNS[0], 'motionTimestamp_sinceReboot', LOGGING_TIME)
    return 'data' if any(k.lower() in names for k in keys) else None


def parse_logging_time(text: str) -> tuple[int, bool]:
    """
    Return a SensorLog ``loggingTime`` as UTC epoch ns and whether it carried a time zone.

    :raises ValueError: the text is not a date and time.
    """
    s = text.strip()
    for fmt in _TIME_FORMATS:
        try:
            dt = datetime.strptime(s, fmt)
            break
        except ValueError:
            continue
    else:
        dt = datetime.fromisoformat(s)
    has_tz = dt.tzinfo is not None
    if not has_tz:
        dt = dt.replace(tzinfo=timezone.utc)
    whole = int(dt.replace(microsecond=0).timestamp())
    return whole * 1_000_000_000 + dt.microsecond * 1000, has_tz


def _sensor_indices(p: Probe, names: dict[str, list[tuple[int, str]]], wanted: Sequence[str],
                    sensor: str) -> list[tuple[int, str]]:
    """Return (index, unit) of a sensor's four columns; MissingSensorError when absent."""
    missing = [w for w in wanted if w.lower() not in names]
    if missing:
        raise MissingSensorError(p.label, f'no {sensor}: missing columns {missing}; headers '
                                 f'seen: {shown(list(p.header))}', p.header_line)
    for w in wanted:
        if len(names[w.lower()]) > 1:
            raise InputError(p.label, f'column {w!r} appears {len(names[w.lower()])} times in the '
                             f'header (columns {[i + 1 for i, _ in names[w.lower()]]}): expected '
                             'it once', p.header_line)
    return [names[w.lower()][0] for w in wanted]


def _factor(p: Probe, unit: str, table: dict[str, float], column: str) -> float:
    """Return the factor for a header unit; InputError for a unit not in ``table``."""
    if unit.lower() not in table:
        raise InputError(p.label, f'unexpected unit {unit!r} in column {column!r}: expected '
                         f'one of {list(table)}', p.header_line)
    return table[unit.lower()]


def _stream(p: Probe, cols: Columns, idx: list[tuple[int, str]], factor: float, sensor: str,
            boot_ns: int, notes: list[str]) -> Stream:
    """Build one sensor's stream from the wide table (skip its empty rows)."""
    t = cols.values[idx[0][0]]
    values = np.column_stack([cols.values[i] for i, _ in idx[1:]]) * factor
    ok = np.isfinite(t) & np.isfinite(values).all(axis=1)
    if not ok.all():
        notes.append(f'skipped {int(ok.size - ok.sum())} rows with empty {sensor} cells')
    if not ok.any():
        raise MissingSensorError(p.label, f'no {sensor} samples: every row has empty {sensor} '
                                 'cells')
    t, values, lines = t[ok], values[ok], cols.lines[ok]
    stamp = to_stamps(boot_ns, t, 1_000_000_000, lines, p.label, p.header[idx[0][0]],
                      's since reboot')
    return make_stream(sensor, p.label, t, stamp, values, lines, p.header[idx[0][0]],
                       's since reboot', cols.notes)


def _anchor(p: Probe, names: dict[str, list[tuple[int, str]]], acc_time: int,
            opts: ReadOptions, notes: list[str]) -> Anchor:
    """Return the boot time from the first row's loggingTime and accelerometer stamp."""
    what = 'SensorLog since-reboot time'
    if LOGGING_TIME.lower() not in names:
        return fallback_anchor(opts.start_time_ns, p.source, what)
    i_log = names[LOGGING_TIME.lower()][0][0]
    row = p.first_row
    text = row[i_log] if i_log < len(row) else ''
    acc = row[acc_time] if acc_time < len(row) else ''
    try:
        logged_ns, has_tz = parse_logging_time(text)
    except ValueError as err:
        raise InputError(p.label, f'unreadable cell {shown(text)} in column '
                         f'{p.header[i_log]!r}: expected a date and time like 2019-03-20 '
                         '14:57:43.123 +0100', p.first_line) from err
    try:
        acc_s = parse_number(acc, p.dialect.decimal_comma)
        if not math.isfinite(acc_s * 1e9):
            raise ValueError(acc)
    except ValueError as err:
        raise InputError(p.label, f'unusable cell {shown(acc)} in column '
                         f'{p.header[acc_time]!r}: expected the first row to carry a finite '
                         'accelerometer stamp (s) to anchor the since-reboot clock',
                         p.first_line) from err
    if not has_tz:
        notes.append('loggingTime has no time zone: taken as UTC')
    boot = logged_ns - int(round(acc_s * 1e9))
    if not 0 <= boot <= MAX_STAMP_NS:
        raise InputError(p.label, f'loggingTime {shown(text)} minus the accelerometer stamp '
                         f'{shown(acc)} s is not a UTC time from 1970 to 2038-01-19: expected '
                         'the boot time of the phone', p.first_line)
    return Anchor(boot, f"{what} anchored by the first row's loggingTime {text!r} minus its "
                        f'accelerometer stamp {acc_s:.6f} s (boot at {format_utc(boot)})')


def read(probes: Sequence[Probe], opts: ReadOptions, meter: ProgressMeter) -> ImuRecording:
    """
    Read one SensorLog recording (a single wide CSV).

    :param probes: the CSV, probed.
    :param opts: ``start_time_ns`` anchors the clock when there is no ``loggingTime`` column.
    :param meter: progress.
    :raises MissingSensorError: the accelerometer or gyroscope columns are missing.
    :raises MultipleRecordingsError: more than one SensorLog CSV.
    """
    if len(probes) > 1:
        raise MultipleRecordingsError(probes[0].label, f'{len(probes)} SensorLog files found: '
                                      f'{[p.label for p in probes]}. SensorLog writes one CSV '
                                      'per recording: pass one')
    p = probes[0]
    names = _columns(p)
    acc = _sensor_indices(p, names, ACCEL_COLUMNS, 'accelerometer')
    gyr = _sensor_indices(p, names, GYRO_COLUMNS, 'gyroscope')
    acc_factor = _factor(p, acc[1][1], ACCEL_FACTORS, p.header[acc[1][0]])
    gyro_factor = _factor(p, gyr[1][1], GYRO_FACTORS, p.header[gyr[1][0]])
    notes = [f'iOS accelerations in g with the opposite sign: multiplied by {acc_factor}']
    anchor = _anchor(p, names, acc[0][0], opts, notes)
    wanted = {i: to_reading_or_nan for i, _ in acc[1:] + gyr[1:]}
    wanted.update({acc[0][0]: to_float_or_nan, gyr[0][0]: to_float_or_nan})
    cols = read_columns(p, wanted, meter)
    accel = _stream(p, cols, acc, acc_factor, 'accelerometer', anchor.ns, notes)
    gyro = _stream(p, cols, gyr, gyro_factor, 'gyroscope', anchor.ns, notes)
    return build_recording('sensorlog', accel, gyro, anchor.description, [p.label], notes)
