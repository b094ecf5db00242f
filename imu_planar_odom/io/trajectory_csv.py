"""
The ``track`` output: one CSV row per pose, header ``t,x,y,yaw,v,d,stationary``.

The rows are formatted by Python (:func:`pose_rows`), a chunk at a time, into a file staged by
:class:`~imu_planar_odom.io.signals_and_staging.StagedFiles`; :func:`read_trajectory_csv` reads
it, or a ground truth (the same columns without ``stationary``), back. Columns and units: see
docs/recordings.md, *track*.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain
import math
from pathlib import Path

from imu_planar_odom.core.offline import Trajectory
from imu_planar_odom.io.errors import InputError, OutputError
from imu_planar_odom.io.signals_and_staging import check_output, StagedFiles
import numpy as np

HEADER = 't,x,y,yaw,v,d'
#: ``track``'s header: ``stationary``, 1 while a zero-velocity update holds the pose, else 0;
#: then ``x_smoothed``, ``y_smoothed`` (m, odom): the Path as last republished (each moving
#: segment corrected at the stop that ends it), while x, y are the Odometry as published.
TRACK_HEADER = HEADER + ',stationary,x_smoothed,y_smoothed'
#: The header ``track`` wrote before the smoothed columns (still read).
STATIONARY_HEADER = HEADER + ',stationary'
#: Decimals of the float columns.
DECIMALS = 9
#: Rows formatted at a time (memory for the text stays that of a chunk).
CHUNK_ROWS = 65536
#: One row of :data:`HEADER`: the stamp as s.ns, then the five float columns.
_ROW = '%d.%09d' + f',%.{DECIMALS}f' * 5


def write_trajectory_csv(path: Path, traj: Trajectory, force: bool = False) -> None:
    """
    Write ``traj`` to ``path`` atomically.

    :raises OutputError: ``path`` exists and not ``force``, or it cannot be written.
    """
    smoothed = None
    if traj.x_smoothed is not None:
        smoothed = (traj.x_smoothed, traj.y_smoothed)
    write_pose_csv(path, traj.stamp_ns, traj.x, traj.y, traj.yaw, traj.v, traj.d, force,
                   stationary=traj.stationary, smoothed=smoothed)


def write_pose_csv(path: Path, stamp_ns: np.ndarray, x: np.ndarray, y: np.ndarray,
                   yaw: np.ndarray, v: np.ndarray, d: np.ndarray, force: bool = False,
                   stationary: np.ndarray | None = None,
                   smoothed: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """
    Write poses as ``t,x,y,yaw,v,d`` rows to ``path`` atomically (a track or a ground truth).

    :param stamp_ns: (N,) int64 UTC epoch ns.
    :param x: (N,) m in odom; ``y`` likewise; ``yaw`` rad, unwrapped; ``v`` m/s along
        base_link +x; ``d`` path length, m.
    :param stationary: (N,) bool: adds the column ``stationary`` (0/1), as ``track`` writes.
    :param smoothed: (x_smoothed, y_smoothed), (N,) m, with ``stationary``: the last two
        columns of :data:`TRACK_HEADER`.
    :raises OutputError: ``path`` exists and not ``force``, or it cannot be written.
    """
    path = Path(path)
    check_output(path, force)
    columns = [np.asarray(c, dtype=np.float64) for c in (x, y, yaw, v, d)]
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    held = None if stationary is None else np.asarray(stationary).astype(np.int64)
    header = HEADER if held is None else STATIONARY_HEADER
    tail: list[np.ndarray] = []
    if held is not None and smoothed is not None:
        header = TRACK_HEADER
        tail = [np.asarray(c, dtype=np.float64) for c in smoothed]
    try:
        with StagedFiles(path.parent) as stage, open(stage / path.name, 'wb') as f:
            f.write(header.encode('ascii') + b'\n')
            for lo in range(0, stamp_ns.shape[0], CHUNK_ROWS):
                sl = slice(lo, lo + CHUNK_ROWS)
                f.write(pose_rows(stamp_ns[sl], [c[sl] for c in columns],
                                  None if held is None else held[sl], [c[sl] for c in tail]))
    except OSError as err:
        raise OutputError(f'{path}: cannot write: {err}') from err


def pose_rows(stamp_ns: np.ndarray, columns: Sequence[np.ndarray],
              held: np.ndarray | None, tail: Sequence[np.ndarray] = ()) -> bytes:
    """
    Return the CSV rows of some poses, each ended by a newline, as ASCII bytes.

    Python's ``%`` formatting, one call for all the rows: ``%.9f`` is the correctly rounded
    decimal of the float64 value (as ``format(v, '.9f')``; ``-0.0`` keeps its sign).

    :param stamp_ns: (N,) int64 ns, written as seconds exact to the ns (``s.nnnnnnnnn``).
    :param columns: x, y, yaw, v, d: (N,) float64, written with nine decimals.
    :param held: (N,) int 0/1, the ``stationary`` column, or None for none.
    :param tail: float64 columns after ``stationary`` (``x_smoothed``, ``y_smoothed``).
    """
    sec, nsec = np.divmod(np.asarray(stamp_ns, dtype=np.int64), 1_000_000_000)
    cells = [sec.tolist(), nsec.tolist(), *(np.asarray(c).tolist() for c in columns)]
    row = _ROW
    if held is not None:
        cells.append(np.asarray(held, dtype=np.int64).tolist())
        row += ',%d'
        for c in tail:
            cells.append(np.asarray(c).tolist())
            row += f',%.{DECIMALS}f'
    text = (row + '\n') * len(cells[0]) % tuple(chain.from_iterable(zip(*cells)))
    return text.encode('ascii')


def _stamp_ns(text: str) -> int:
    """Return a ``t`` cell (UTC epoch s, e.g. ``1700000000.010000000``) as int ns, exactly."""
    text = text.strip()
    whole, dot, frac = text.partition('.')
    if whole.isdigit() and (not dot or (frac.isdigit() and len(frac) <= 9)):
        return int(whole) * 1_000_000_000 + int(frac.ljust(9, '0') if frac else 0)
    value = float(text)  # e.g. 1.7e9: exact only to float precision
    if not math.isfinite(value) or value < 0:
        raise ValueError(f'expected a non-negative time in s, got {text!r}')
    return int(round(value * 1e9))


def read_trajectory_csv(path: Path) -> dict[str, np.ndarray]:
    """
    Read a ``t,x,y,yaw,v,d`` file (``track``'s output, or a ground truth in its columns).

    The columns after ``d`` (``stationary``, ``x_smoothed``, ``y_smoothed``) come by name.

    :returns: ``t`` as int64 UTC epoch ns, the other columns as float64 arrays.
    :raises InputError: unreadable file, wrong header, a row that is not six numbers, or
        times that do not increase (with the file and line).
    """
    path = Path(path)
    try:
        with open(path, encoding='utf-8-sig') as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, f'cannot read: {err}') from err
    lines = text.splitlines()
    header = lines[0].strip().replace(' ', '') if lines else ''
    if header not in (HEADER, STATIONARY_HEADER, TRACK_HEADER):
        raise InputError(path, f'expected the header {HEADER!r} (or {TRACK_HEADER!r}), got '
                         f'{header!r}', line=1)
    width = header.count(',') + 1
    stamps: list[int] = []
    rows: list[list[float]] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(',')
        try:
            if len(cells) != width:
                raise ValueError(f'expected {width} comma-separated values, got {len(cells)}')
            stamp = _stamp_ns(cells[0])
            values = [float(c) for c in cells[1:]]
            if not all(math.isfinite(v) for v in values):
                raise ValueError('a value is not finite')
        except ValueError as err:
            raise InputError(path, f'unparsable row {line[:60]!r}: {err}', line=number) from err
        if stamps and stamp <= stamps[-1]:
            raise InputError(path, f't = {cells[0].strip()} s is not after the previous row, at '
                             f'{stamps[-1] * 1e-9:.9f} s: expected increasing times',
                             line=number)
        stamps.append(stamp)
        rows.append(values)
    vals = np.asarray(rows, dtype=np.float64).reshape(-1, width - 1)
    out = {'t': np.asarray(stamps, dtype=np.int64)}
    for k, name in enumerate(header.split(',')[1:]):
        out[name] = vals[:, k]
    return out
