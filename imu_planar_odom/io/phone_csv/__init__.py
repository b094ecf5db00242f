"""
Phone-app CSV readers: one recording (export folder, zip, or CSV files) to an ImuRecording.

:func:`read_recording` picks the files of one recording (:func:`select_recording`) and reads
them with the app's reader (:data:`READERS`). See docs/recordings.md, *Formats* and *Choosing
the files*.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import os
from pathlib import Path

from imu_planar_odom.io.errors import (MissingSensorError, MultipleRecordingsError,
                                       UnknownFormatError)
from imu_planar_odom.io.phone_csv import generic, matlab, phyphox, sensorlog, sensorlogger
from imu_planar_odom.io.phone_csv.cells import shown
from imu_planar_odom.io.phone_csv.dialect import header_summary, Probe, probe
from imu_planar_odom.io.phone_csv.inputs import expand_inputs
from imu_planar_odom.io.phone_csv.options import FORMATS, ReadOptions
from imu_planar_odom.io.phone_csv.table import ProgressMeter
from imu_planar_odom.io.recording import ImuRecording

__all__ = ['FORMATS', 'detect_format', 'read_recording']

#: App -> classifier returning ``'data'``, ``'meta'`` or ``None`` for a probed file.
#: The order matters only for headers two apps could share (none known).
CLASSIFIERS: dict[str, Callable[[Probe], str | None]] = {
    'sensorlogger': sensorlogger.classify,
    'sensorlog': sensorlog.classify,
    'phyphox': phyphox.classify,
    'matlab': matlab.classify,
}


@dataclass(frozen=True)
class Selection:
    """
    The files of one recording and the app that wrote them.

    :param fmt: the app, one of the keys of :data:`CLASSIFIERS`.
    :param probes: its data and metadata files.
    :param ignored: files seen but not used (other apps' or unrecognised), for notes.
    """

    fmt: str
    probes: tuple[Probe, ...]
    ignored: tuple[str, ...]


def classify(p: Probe) -> tuple[str, str] | None:
    """Return ``(app, 'data' or 'meta')`` for a probed file, or ``None`` if no app wrote it."""
    for fmt, fn in CLASSIFIERS.items():
        role = fn(p)
        if role is not None:
            return fmt, role
    return None


def _where(probes: Sequence[Probe]) -> str:
    """Return a path naming all probed files together, for error messages."""
    labels = [p.label for p in probes]
    try:
        return os.path.commonpath(labels) or labels[0]
    except ValueError:
        return labels[0]


def _group_name(group: str, probes: Sequence[Probe]) -> str:
    """Return a short description of one recording folder and its data files."""
    names = ', '.join(sorted(p.source.name for p in probes)[:6])
    more = f', ... ({len(probes)} files)' if len(probes) > 6 else ''
    return f'{group or "the files given"} ({names}{more})'


def select_recording(probes: Sequence[Probe], fmt: str = 'auto') -> Selection:
    """
    Return the files of the one recording among ``probes``.

    :param probes: every file found, probed.
    :param fmt: ``'auto'`` or the app to read (one of :data:`CLASSIFIERS`).
    :raises UnknownFormatError: a file named directly, or every file, is not the app's.
    :raises MultipleRecordingsError: several folders hold data files, or several apps do.
    """
    data: list[tuple[Probe, str]] = []
    meta: list[tuple[Probe, str]] = []
    ignored: list[str] = []
    for p in probes:
        kind = classify(p)
        if kind is not None and fmt not in ('auto', kind[0]):
            kind = None
        if kind is None:
            if p.source.explicit:
                expected = 'the headers of a known phone app' if fmt == 'auto' else \
                    f'{fmt} headers'
                raise UnknownFormatError(p.label, f'unknown format: expected {expected} '
                                         f'(formats: {", ".join(CLASSIFIERS)}, or generic with '
                                         f'a column mapping); headers seen: '
                                         f'{shown(list(p.header))}',
                                         p.header_line)
            ignored.append(p.label)
        elif kind[1] == 'data':
            data.append((p, kind[0]))
        else:
            meta.append((p, kind[0]))
    if not data:
        what = 'a known phone app' if fmt == 'auto' else fmt
        raise UnknownFormatError(_where(probes), f'unknown format: no file has the headers of '
                                 f'{what}; headers seen: {header_summary(probes)}')
    groups: dict[str, list[Probe]] = {}
    for p, _ in data:
        groups.setdefault(p.source.group, []).append(p)
    if len(groups) > 1:
        found = '; '.join(_group_name(g, ps) for g, ps in groups.items())
        raise MultipleRecordingsError(_where([p for p, _ in data]), f'{len(groups)} recordings '
                                      f'found: {found}. Pass the folder or files of one '
                                      'recording')
    apps = sorted({f for _, f in data})
    if len(apps) > 1:
        found = '; '.join(f'{a}: ' + ', '.join(p.label for p, f in data if f == a)
                          for a in apps)
        raise MultipleRecordingsError(_where([p for p, _ in data]), f'files of several apps '
                                      f'found ({found}). Pass the files of one recording')
    group = next(iter(groups))
    chosen = [p for p, _ in data]
    for p, f in meta:
        if f == apps[0] and p.source.group == group:
            chosen.append(p)
        else:
            ignored.append(p.label)
    return Selection(apps[0], tuple(chosen), tuple(ignored))


def detect_format(files: Sequence[Path | str]) -> str:
    """
    Return the app that wrote one recording: ``'sensorlogger'``, ``'phyphox'``, ...

    :param files: an export folder, a zip of it, or its CSV files.
    :raises UnknownFormatError: no app's headers were recognised (the message lists them).
    :raises MultipleRecordingsError: the input holds several recordings.
    """
    probes = [probe(s) for s in expand_inputs(files)]
    return select_recording(probes).fmt


#: App -> reader of its selected files.
READERS: dict[str, Callable[[Sequence[Probe], ReadOptions, ProgressMeter], ImuRecording]] = {
    'sensorlogger': sensorlogger.read,
    'phyphox': phyphox.read,
    'sensorlog': sensorlog.read,
    'matlab': matlab.read,
    'generic': generic.read,
}


def read_recording(
    inputs: Sequence[Path | str],
    fmt: str = 'auto',
    columns: Mapping[str, str] | None = None,
    accel_unit: str = 'm/s2',
    gyro_unit: str = 'rad/s',
    time_unit: str = 's',
    start_time_ns: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ImuRecording:
    """
    Read one phone recording into an :class:`ImuRecording`.

    :param inputs: an export folder, a zip of it, or its CSV files.
    :param fmt: ``'auto'`` or one of :data:`FORMATS`.
    :param columns: generic only: keys ``t, ax, ay, az, gx, gy, gz`` -> header names.
    :param accel_unit: generic only: ``'g'`` or ``'m/s2'``.
    :param gyro_unit: generic only: ``'rad/s'`` or ``'deg/s'``.
    :param time_unit: generic only: ``'s'``, ``'ms'``, ``'us'`` or ``'ns'``.
    :param start_time_ns: UTC epoch ns of relative time 0 when the export gives no absolute
        start; otherwise the file's modification time is used (``time_base`` says which).
    :param progress: called as ``progress(bytes_done, bytes_total)`` after each file read.
    :returns: the merged recording, on the gyroscope's stamps.
    :raises OptionError: an unknown format or unit, or an incomplete generic mapping.
    :raises UnknownFormatError: no app's headers were recognised (the message lists them).
    :raises MultipleRecordingsError: the input holds several recordings (listed).
    :raises MissingSensorError: the accelerometer or the gyroscope is missing.
    :raises InputError: bad data, at ``file:line``.
    """
    opts = ReadOptions(fmt=fmt, columns=dict(columns or {}), accel_unit=accel_unit,
                       gyro_unit=gyro_unit, time_unit=time_unit, start_time_ns=start_time_ns)
    probes = [probe(s) for s in expand_inputs(inputs)]
    if fmt == 'generic':
        chosen, ignored = tuple(probes), ()
    else:
        selection = select_recording(probes, fmt)
        fmt, chosen, ignored = selection.fmt, selection.probes, selection.ignored
    meter = ProgressMeter(sum(p.source.size for p in chosen), progress)
    try:
        rec = READERS[fmt](chosen, opts, meter)
    except MissingSensorError as err:
        if not ignored:
            raise
        # The sensor may be in a file whose header no app's reader recognised: show it.
        unread = [p for p in probes if p.label in ignored]
        raise MissingSensorError(err.path, f'{err.message}; files not recognised (ignored): '
                                 f'{header_summary(unread)}', err.line) from err
    meter.finish()
    if not ignored:
        return rec
    shown = ', '.join(ignored[:5]) + (f', ... ({len(ignored)} files)'
                                      if len(ignored) > 5 else '')
    return rec.with_note(f'ignored {shown}')
