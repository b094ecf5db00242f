"""
MATLAB Mobile logs saved as CSV: one file per sensor, header ``timestamp,X,Y,Z``.

The sensor is told by the file name, confirmed by the values. See docs/recordings.md, *MATLAB
Mobile*.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
import re

from imu_planar_odom.io.errors import InputError, MissingSensorError, MultipleRecordingsError
from imu_planar_odom.io.phone_csv.cells import Cell, Converter, shown, to_int, to_reading
from imu_planar_odom.io.phone_csv.dialect import header_summary, Probe
from imu_planar_odom.io.phone_csv.merge import (build_recording, make_stream, Stream, to_stamps,
                                                WITH_G_MIN)
from imu_planar_odom.io.phone_csv.options import ReadOptions
from imu_planar_odom.io.phone_csv.table import ProgressMeter, read_columns
from imu_planar_odom.io.recording import ImuRecording
import numpy as np

_ACCEL_NAME = re.compile(r'acc', re.IGNORECASE)
_GYRO_NAME = re.compile(r'angular|gyro', re.IGNORECASE)
_OTHER_NAME = re.compile(r'magnet|orient|position', re.IGNORECASE)

#: Mean norm, in the file's unit, separating an accelerometer with gravity (≈ 9.8 m/s²) from a
#: gyroscope (rad/s, far below 9.8 on a phone moved by hand): the readers' one threshold.
NORM_SPLIT = WITH_G_MIN

_DATE_FORMATS = ('%d-%b-%Y', '%Y-%m-%d', '%d.%m.%Y', '%m/%d/%Y')
_EXAMPLE = '25-Nov-2025 12:07:58.679'


def classify(p: Probe) -> str | None:
    """Return ``'data'`` for a ``timestamp,X,Y,Z`` file, else ``None``."""
    h = [c.lower() for c in p.header]
    return 'data' if h[:1] == ['timestamp'] and {'x', 'y', 'z'} <= set(h[1:]) else None


def _role_by_name(p: Probe) -> str | None:
    """Return ``'accel'``, ``'gyro'``, ``'other'`` or ``None`` from the file name."""
    stem = Path(p.source.name).stem
    if _GYRO_NAME.search(stem):
        return 'gyro'
    if _ACCEL_NAME.search(stem):
        return 'accel'
    if _OTHER_NAME.search(stem):
        return 'other'
    return None


def _date_ns(date: str) -> int:
    """Return midnight UTC of a date string as epoch ns (ValueError if unreadable)."""
    for fmt in _DATE_FORMATS:
        try:
            d = datetime.strptime(date, fmt).replace(tzinfo=timezone.utc)
            return int(d.timestamp()) * 1_000_000_000
        except ValueError:
            continue
    raise ValueError(date)


def to_datetime_ns(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """Convert ``25-Nov-2025 12:07:58.679`` strings (UTC assumed) to epoch ns."""
    out = np.empty(len(cells), dtype=np.int64)
    days: dict[str, int] = {}
    for k, (text, line) in enumerate(zip(cells, lines)):
        date, _, clock = text.strip().partition(' ')
        try:
            day = days.get(date)
            if day is None:
                day = days[date] = _date_ns(date)
            h, m, s = clock.split(':') if clock else ('0', '0', '0')
            out[k] = day + (int(h) * 3600 + int(m) * 60) * 1_000_000_000 + \
                round(float(s) * 1e9)
        except (ValueError, OverflowError) as err:
            raise InputError(cell.path, f'unreadable time {shown(text)} in column '
                             f'{cell.column!r}: expected a date and time like {_EXAMPLE}',
                             line) from err
    return out


@dataclass(frozen=True)
class _Read:
    """One file read: its stream, the mean norm of its values and how its time was written."""

    stream: Stream
    norm: float
    strings: bool


def _read(p: Probe, sensor: str, meter: ProgressMeter) -> _Read:
    """Read one MATLAB file (numeric ms or timetable strings) into a stream."""
    it = p.index('timestamp', 'ms since the epoch, or a date-time string')
    ix, iy, iz = (p.index(a, f'{sensor} {a}') for a in ('X', 'Y', 'Z'))
    first = p.first_row[it].strip() if it < len(p.first_row) else ''
    strings = bool(first) and not re.fullmatch(r'[-+0-9.eE]+', first)
    conv: Converter = to_datetime_ns if strings else to_int
    cols = read_columns(p, {it: conv, ix: to_reading, iy: to_reading, iz: to_reading}, meter,
                        final_break=True)
    t = cols.values[it]
    unit = 'ns (from date-time strings)' if strings else 'ms since the epoch'
    stamp = t if strings else to_stamps(0, t, 1_000_000, cols.lines, p.label, p.header[it], unit)
    values = np.column_stack([cols.values[ix], cols.values[iy], cols.values[iz]])
    norm = float(np.mean(np.linalg.norm(values, axis=1)))
    return _Read(make_stream(sensor, p.label, t, stamp, values, cols.lines, p.header[it], unit,
                             cols.notes), norm, strings)


def _pairs(accels: Sequence[Probe], gyros: Sequence[Probe]) -> str:
    """Return the recordings found, pairing files whose names differ only by the sensor."""
    def key(p: Probe) -> str:
        stem = Path(p.source.name).stem
        return re.sub(r'[_\-\s]*(acceleration|accel|acc|angularvelocity|gyroscope|gyro)'
                      r'[_\-\s]*', '', stem, flags=re.IGNORECASE)

    keys = sorted({key(p) for p in (*accels, *gyros)})
    parts = []
    for k in keys:
        files = [p.source.name for p in (*accels, *gyros) if key(p) == k]
        parts.append(f'{k or "(unnamed)"}: {" + ".join(files)}')
    return '; '.join(parts)


def read(probes: Sequence[Probe], opts: ReadOptions, meter: ProgressMeter) -> ImuRecording:
    """
    Read one MATLAB Mobile recording (an acceleration and an angular-velocity CSV).

    :param probes: the CSV files, probed.
    :param opts: unused (the stamps are absolute).
    :param meter: progress.
    :raises InputError: a file's name contradicts its values.
    :raises MissingSensorError: no accelerometer or no gyroscope file.
    :raises MultipleRecordingsError: several accelerometer or gyroscope files.
    """
    named = [(p, _role_by_name(p)) for p in probes]
    notes = [f'ignored {p.label} (not an accelerometer or gyroscope)'
             for p, r in named if r == 'other']
    accels = [p for p, r in named if r == 'accel']
    gyros = [p for p, r in named if r == 'gyro']
    unnamed = [p for p, r in named if r is None]
    if len(accels) > 1 or len(gyros) > 1:
        raise MultipleRecordingsError(probes[0].label, f'{len(accels)} acceleration and '
                                      f'{len(gyros)} gyroscope files found, several recordings: '
                                      f'{_pairs(accels, gyros)}. Pass the two files of one')
    reads: dict[str, list[_Read]] = {'accel': [], 'gyro': []}
    for role, ps in (('accel', accels), ('gyro', gyros)):
        for p in ps:
            r = _read(p, 'accelerometer' if role == 'accel' else 'gyroscope', meter)
            looks = 'accel' if r.norm > NORM_SPLIT else 'gyro'
            if looks != role:
                expected = ('≈ 9.8 m/s² for an accelerometer with gravity' if role == 'accel'
                            else f'well below {NORM_SPLIT} rad/s for a gyroscope')
                raise InputError(p.label, f'the file name says {role}, but the mean norm of '
                                 f'X,Y,Z is {r.norm:.3g} (expected {expected}): the name and '
                                 'the values do not match')
            reads[role].append(r)
    for p in unnamed:
        r = _read(p, 'sensor', meter)
        role = 'accel' if r.norm > NORM_SPLIT else 'gyro'
        sensor = 'accelerometer' if role == 'accel' else 'gyroscope'
        notes.append(f'{p.label}: the name does not say the sensor; mean norm {r.norm:.3g} '
                     f'reads as the {sensor}')
        reads[role].append(_Read(replace(r.stream, sensor=sensor), r.norm, r.strings))
    seen = header_summary(probes)
    for role, sensor in (('accel', 'accelerometer'), ('gyro', 'gyroscope')):
        if not reads[role]:
            raise MissingSensorError(probes[0].label, f'no {sensor}: expected a file named '
                                     f'like {role == "accel" and "acceleration" or "gyroscope"}'
                                     f'.csv; files seen: {seen}')
        if len(reads[role]) > 1:
            raise MultipleRecordingsError(probes[0].label, f'several {sensor} files: '
                                          f'{[r.stream.label for r in reads[role]]}. Pass the '
                                          'two files of one recording')
    acc, gyr = reads['accel'][0], reads['gyro'][0]
    if acc.strings or gyr.strings:
        anchor = ('absolute stamps from Timestamp date-time strings, which carry no time zone: '
                  'taken as UTC')
    else:
        anchor = "absolute UTC stamps from the 'timestamp' column (ms since the epoch)"
    return build_recording('matlab', acc.stream, gyr.stream, anchor,
                           [acc.stream.label, gyr.stream.label], notes)
