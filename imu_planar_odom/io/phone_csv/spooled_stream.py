"""
One sensor's samples kept on disk: the streaming twin of :class:`~.merge.Stream`.

A :class:`StreamBuilder` takes a file's converted columns a block at a time and applies what
:func:`~.merge.to_stamps` and :func:`~.merge.make_stream` apply to the whole file: the stamp
range check, the backwards-time check (carried across blocks) and the dropping of repeated
stamps (the first block row compared with the last row before it). The rows go to a
:class:`~imu_planar_odom.io.spool.Spool`; a :class:`SpooledStream` reads them back in chunks,
with the same values as the in-memory stream, bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from imu_planar_odom.io.chunked_median import chunked_median, chunked_median_above
from imu_planar_odom.io.phone_csv.merge import (check_increasing, check_stamp_range, Stream,
                                                to_stamps)
from imu_planar_odom.io.spool import intervals, Spool, SpoolArena
import numpy as np

#: One spooled sample: stamp (int64 UTC epoch ns) and the three values (m/s² or rad/s).
STREAM_ROW = np.dtype([('t', '<i8'), ('v', '<f8', (3,))])


class SpooledStream:
    """
    One sensor's samples on disk, on its own clock.

    :param sensor: ``'accelerometer'``, ``'gyroscope'`` or ``'gravity'``.
    :param label: the file it came from.
    :param spool: the rows (:data:`STREAM_ROW`), strictly increasing stamps, at least one.
    :param duplicates: rows dropped because their stamp repeated the previous one.
    :param notes: what reading the file dropped.
    :param factors: multipliers applied, in order, to the values as they are read (a sign
        flip, a unit change), as :meth:`.merge.Stream.scaled` applies them in memory.
    """

    def __init__(self, sensor: str, label: str, spool: Spool, duplicates: int = 0,
                 notes: tuple[str, ...] = (), factors: tuple[float, ...] = ()) -> None:
        self.sensor = sensor
        self.label = label
        self.spool = spool
        self.duplicates = duplicates
        self.notes = notes
        self.factors = factors
        first, last = spool.read(0, 1), spool.read(len(spool) - 1, len(spool))
        self.first_ns = int(first['t'][0])
        self.last_ns = int(last['t'][0])

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.spool)

    def scaled(self, factor: float) -> SpooledStream:
        """Return the same stream with its values multiplied by ``factor``."""
        return SpooledStream(self.sensor, self.label, self.spool, self.duplicates, self.notes,
                             self.factors + (factor,))

    def chunks(self, rows: int | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield ``(stamps, values)`` in order: int64 (K,) ns and float64 (K, 3)."""
        for part in self.spool.chunks(rows):
            values = np.ascontiguousarray(part['v'])
            for factor in self.factors:
                values = values * factor
            yield np.ascontiguousarray(part['t']), values

    def intervals(self) -> Iterator[np.ndarray]:
        """Yield the sample intervals in order, int64 ns (one fewer than the samples)."""
        for _, dt in intervals(part['t'] for part in self.spool.chunks()):
            yield dt

    def norm_median_above(self, threshold: float) -> bool:
        """Return True when the median of the per-sample norms is above ``threshold``."""
        return chunked_median_above(
            lambda: (np.linalg.norm(v, axis=1) for _, v in self.chunks()), threshold)

    def norm_median_below(self, threshold: float) -> bool:
        """Return True when the median of the per-sample norms is below ``threshold``."""
        # The median of the negated norms is the negated median, bit for bit.
        return chunked_median_above(
            lambda: (-np.linalg.norm(v, axis=1) for _, v in self.chunks()), -threshold)

    def median_period(self) -> float | None:
        """Return the median sample interval, ns, as :func:`find_gaps` takes it; None below 3."""
        if len(self) < 3:
            return None
        return chunked_median(self.intervals)


class StreamBuilder:
    """
    Check one sensor's blocks of rows and spool them (:func:`~.merge.make_stream`'s work).

    :param sensor: ``'accelerometer'``, ``'gyroscope'`` or ``'gravity'``.
    :param label: the file, for messages.
    :param column: the time column's header, for messages.
    :param unit: the unit of the times as written, for messages.
    :param spools: where the spool comes from.
    :param anchor_ns: UTC epoch ns of time 0 for relative times (converted by
        :func:`~.merge.to_stamps`), or None when the times are the stamps (int64 ns).
    :param ns_per_unit: ns per unit of the times, with ``anchor_ns``.
    :param factor: multiplier of the values as read (a unit change), or None.
    """

    def __init__(self, sensor: str, label: str, column: str, unit: str,
                 spools: SpoolArena, anchor_ns: int | None = None,
                 ns_per_unit: int = 1, factor: float | None = None) -> None:
        self.sensor, self.label, self.column, self.unit = sensor, label, column, unit
        self.anchor_ns, self.ns_per_unit, self.factor = anchor_ns, ns_per_unit, factor
        self.spool = spools.new(STREAM_ROW)
        self.duplicates = 0
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, t: np.ndarray, xyz: Sequence[np.ndarray], lines: np.ndarray) -> None:
        """
        Check and spool one block.

        :param t: the times as written (float64 in ``unit``, or int64 stamps).
        :param xyz: the x, y and z columns, already converted.
        :param lines: 1-based line of each row.
        :raises InputError: a stamp outside 1970..2038, or time goes backwards.
        """
        if t.shape[0] == 0:
            return
        if self.anchor_ns is not None:
            stamp = to_stamps(self.anchor_ns, t, self.ns_per_unit, lines, self.label,
                              self.column, self.unit)
        else:
            stamp = t
        check_stamp_range(stamp, t, lines, self.label, self.column, self.unit)
        if self._prev is not None:
            prev_t, prev_stamp, prev_line = self._prev
            check_increasing(np.concatenate([prev_t, t[:1]]),
                             np.concatenate([prev_line, lines[:1]]), self.label, self.column,
                             self.unit)
        check_increasing(t, lines, self.label, self.column, self.unit)
        values = np.column_stack(list(xyz))
        if self.factor is not None:
            values = values * self.factor
        keep = np.ones(stamp.shape[0], dtype=bool)
        keep[1:] = stamp[1:] != stamp[:-1]
        if self._prev is not None:
            keep[0] = stamp[0] != self._prev[1][0]
        self.duplicates += int(keep.size - np.count_nonzero(keep))
        rows = np.empty(int(np.count_nonzero(keep)), dtype=STREAM_ROW)
        rows['t'] = stamp[keep]
        rows['v'] = values[keep]
        self.spool.append(rows)
        self._prev = (t[-1:], stamp[-1:], lines[-1:])

    def finish(self, notes: tuple[str, ...] = ()) -> SpooledStream:
        """Return the stream spooled so far (at least one row must have been added)."""
        return SpooledStream(self.sensor, self.label, self.spool, self.duplicates, notes)


#: A sensor stream in memory or on disk: the readers treat both alike.
AnyStream = Stream | SpooledStream
