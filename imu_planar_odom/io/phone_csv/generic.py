"""
Generic CSV: one file, its columns and units named by the caller.

See docs/recordings.md, *Generic CSV*.
"""

from __future__ import annotations

from collections.abc import Sequence

from imu_planar_odom.io.errors import InputError, MultipleRecordingsError
from imu_planar_odom.io.phone_csv.cells import to_float, to_int, to_reading
from imu_planar_odom.io.phone_csv.dialect import header_summary, Probe
from imu_planar_odom.io.phone_csv.merge import (Anchor, build_recording, fallback_anchor,
                                                make_stream, to_stamps)
from imu_planar_odom.io.phone_csv.options import (
    ACCEL_UNITS, GENERIC_KEYS, GYRO_UNITS, ReadOptions, TIME_UNITS)
from imu_planar_odom.io.phone_csv.table import ProgressMeter, read_columns
from imu_planar_odom.io.recording import ImuRecording
import numpy as np

#: 2000-01-01T00:00Z in epoch ns: earlier first stamps are taken as relative times.
EPOCH_MIN_NS = 946_684_800 * 1_000_000_000


def read(probes: Sequence[Probe], opts: ReadOptions, meter: ProgressMeter) -> ImuRecording:
    """
    Read one generic CSV with the caller's column mapping and units.

    :param probes: the candidate files; the one whose header holds every mapped column is read.
    :param opts: ``columns``, ``accel_unit``, ``gyro_unit``, ``time_unit``, ``start_time_ns``.
    :param meter: progress.
    :raises InputError: a mapped column is missing (the message lists the headers seen).
    :raises MultipleRecordingsError: several files hold every mapped column.
    """
    names = [opts.columns[k] for k in GENERIC_KEYS]
    fits = [p for p in probes if {n.lower() for n in names} <= {h.lower() for h in p.header}]
    if len(fits) > 1:
        raise MultipleRecordingsError(fits[0].label, f'{len(fits)} files hold the mapped '
                                      f'columns: {[p.label for p in fits]}. The generic format '
                                      'reads one CSV: pass one')
    if not fits:
        if len(probes) == 1:
            p = probes[0]
            for key in GENERIC_KEYS:
                p.index(opts.columns[key], f'mapped to {key!r}')
        raise InputError(probes[0].label, f'no file holds all mapped columns {names}; headers '
                         f'seen: {header_summary(probes)}')
    p = fits[0]
    idx = {k: p.index(opts.columns[k], f'mapped to {k!r}') for k in GENERIC_KEYS}
    wanted = {i: to_reading for k, i in idx.items() if k != 't'}
    wanted[idx['t']] = to_int if opts.time_unit == 'ns' else to_float
    cols = read_columns(p, wanted, meter)
    t, column = cols.values[idx['t']], p.header[idx['t']]
    per = TIME_UNITS[opts.time_unit]
    if t.shape[0] and float(t[0]) * per >= EPOCH_MIN_NS:
        anchor = Anchor(0, f'absolute UTC stamps from column {column!r} '
                        f'({opts.time_unit} since the epoch)')
    else:
        anchor = fallback_anchor(opts.start_time_ns, p.source,
                                 f'relative time in column {column!r} ({opts.time_unit})')
    stamp = to_stamps(anchor.ns, t, per, cols.lines, p.label, column, opts.time_unit)
    acc = np.column_stack([cols.values[idx[k]] for k in ('ax', 'ay', 'az')])
    gyr = np.column_stack([cols.values[idx[k]] for k in ('gx', 'gy', 'gz')])
    acc = acc * ACCEL_UNITS[opts.accel_unit]
    gyr = gyr * GYRO_UNITS[opts.gyro_unit]
    notes = [f'generic mapping {dict(opts.columns)}; accel in {opts.accel_unit}, gyro in '
             f'{opts.gyro_unit}, time in {opts.time_unit}; values taken in the ROS '
             'convention as written']
    accel = make_stream('accelerometer', p.label, t, stamp, acc, cols.lines, column,
                        opts.time_unit, cols.notes)
    gyro = make_stream('gyroscope', p.label, t, stamp, gyr, cols.lines, column, opts.time_unit,
                       cols.notes)
    return build_recording('generic', accel, gyro, anchor.description, [p.label], notes)
