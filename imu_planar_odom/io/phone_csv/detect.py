"""
Tell which app wrote the CSV files and pick the files of one recording.

Each app module classifies a probed file by its header (and, for Sensor Logger's metadata,
its columns): as one of its *data* files, as one of its *metadata* files, or not its own.
Files are grouped by the folder they sit in (phyphox ``meta/`` folded into its parent; files
named one by one form one group); more than one group with data files, or data files of more
than one app, is refused with :class:`MultipleRecordingsError`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import os
from pathlib import Path

from imu_planar_odom.io.errors import MultipleRecordingsError, UnknownFormatError
from imu_planar_odom.io.phone_csv import matlab, phyphox, sensorlog, sensorlogger
from imu_planar_odom.io.phone_csv.cells import shown
from imu_planar_odom.io.phone_csv.dialect import header_summary, Probe, probe
from imu_planar_odom.io.phone_csv.inputs import expand_inputs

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
