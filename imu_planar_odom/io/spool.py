"""
Arrays too long to hold: rows appended to an anonymous temporary file and read back in chunks.

``csv2bag`` streams an export through a few passes (parse, merge, statistics, write) with only
one chunk of rows in memory at a time; what one pass produces for the next is kept in a
:class:`Spool`. The file has no name (``tempfile.TemporaryFile``), so the operating system
removes it when it is closed or the process dies, and nothing is left behind on an error or
an interrupt.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import dataclasses
import os
from pathlib import Path
import tempfile
from types import TracebackType
from typing import BinaryIO

from imu_planar_odom.io.recording import RecordingFacts
import numpy as np

#: Rows read back per chunk by default.
SPOOL_CHUNK_ROWS = 1 << 16


def intervals(stamp_chunks: Iterable[np.ndarray]) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """
    Yield the intervals between consecutive stamps read in chunks, across the chunk edges.

    :param stamp_chunks: increasing int64 stamps, ns, in chunks.
    :returns: an iterator of (the stamp each interval starts at, the interval), int64 ns;
        one fewer interval than stamps in all.
    """
    prev = None
    for part in stamp_chunks:
        if part.size == 0:
            continue
        joined = part if prev is None else np.concatenate([prev, part])
        if joined.size > 1:
            yield joined[:-1], np.diff(joined)
        prev = part[-1:]


class Spool:
    """
    An append-only table of fixed-size rows on disk.

    :param dtype: the row type (e.g. ``np.int64`` or a structured dtype).
    :param directory: where the temporary file goes (default: the system's temporary folder).
    """

    def __init__(self, dtype: np.dtype | type, directory: Path | str | None = None) -> None:
        self.dtype = np.dtype(dtype)
        # Unbuffered: rows are read back with pread, past any buffer of the file object.
        self._file: BinaryIO = tempfile.TemporaryFile(dir=directory, buffering=0)
        self._rows = 0

    def __len__(self) -> int:
        """Return the number of rows appended."""
        return self._rows

    def append(self, rows: np.ndarray) -> None:
        """Append ``rows`` (of :attr:`dtype`, one-dimensional) at the end."""
        arr = np.ascontiguousarray(rows, dtype=self.dtype)
        if arr.ndim != 1:
            raise ValueError(f'spool rows must be one-dimensional, got shape {arr.shape}')
        if arr.size:
            self._file.seek(0, os.SEEK_END)
            self._file.write(memoryview(arr).cast('B'))
            self._rows += int(arr.shape[0])

    def read(self, lo: int, hi: int) -> np.ndarray:
        """Return rows ``lo`` to ``hi`` (exclusive, clipped to the table) as a new array."""
        lo, hi = max(0, lo), min(self._rows, hi)
        if hi <= lo:
            return np.zeros(0, dtype=self.dtype)
        size = self.dtype.itemsize
        out = np.empty(hi - lo, dtype=self.dtype)
        view = memoryview(out).cast('B')
        got = os.preadv(self._file.fileno(), [view], lo * size) if hasattr(os, 'preadv') \
            else self._read_into(view, lo * size)
        if got != (hi - lo) * size:
            raise OSError(f'spool: read {got} of {(hi - lo) * size} bytes at row {lo}')
        return out

    def _read_into(self, view: memoryview, offset: int) -> int:
        """Read into ``view`` at ``offset`` without ``preadv`` (not on every platform)."""
        self._file.seek(offset)
        return self._file.readinto(view) or 0

    def chunks(self, rows: int | None = None) -> Iterator[np.ndarray]:
        """Yield the table in order, ``rows`` (default :data:`SPOOL_CHUNK_ROWS`) at a time."""
        rows = rows or SPOOL_CHUNK_ROWS
        for lo in range(0, self._rows, rows):
            yield self.read(lo, lo + rows)

    def close(self) -> None:
        """Remove the temporary file."""
        self._file.close()

    def __enter__(self) -> Spool:
        """Return the spool; it is closed when the block ends."""
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the spool."""
        self.close()


class SpoolArena:
    """
    The spools of one streamed conversion, so that all of them are removed at its end.

    :param directory: where their temporary files go (default: the system's temporary folder).
    """

    def __init__(self, directory: Path | str | None = None) -> None:
        self.directory = directory
        self._spools: list[Spool] = []

    def new(self, dtype: np.dtype | type) -> Spool:
        """Return a new empty spool of ``dtype`` rows, removed by :meth:`close`."""
        spool = Spool(dtype, self.directory)
        self._spools.append(spool)
        return spool

    def close(self, keep: Spool | None = None) -> None:
        """Remove every spool but ``keep`` (which its owner closes)."""
        for spool in self._spools:
            if spool is not keep:
                spool.close()
        self._spools = [keep] if keep is not None else []


#: One merged sample on disk: stamp (int64 UTC epoch ns), accel (m/s²) and gyro (rad/s).
MERGED_ROW = np.dtype([('t', '<i8'), ('a', '<f8', (3,)), ('g', '<f8', (3,))])


class SpooledRecording:
    """
    A merged recording kept on disk (:data:`MERGED_ROW`), read a range of samples at a time.

    It offers what :func:`~imu_planar_odom.io.bag_writer.write_imu_bag` reads
    (:class:`~imu_planar_odom.io.recording.ImuRows`) and the summary's
    :class:`~imu_planar_odom.io.recording.RecordingFacts`.

    :param spool: the samples, strictly increasing stamps.
    :param facts: what the summary says of them.
    :param median_interval_ns: the median sample interval, ns (None below two samples).
    """

    def __init__(self, spool: Spool, facts: RecordingFacts,
                 median_interval_ns: float | None) -> None:
        self._spool = spool
        self._facts = facts
        self._median = median_interval_ns

    @property
    def source_format(self) -> str:
        """Return the app the data came from."""
        return self._facts.source_format

    @property
    def time_base(self) -> str:
        """Return the sentence on the clock and the anchor of the stamps."""
        return self._facts.time_base

    @property
    def sources(self) -> tuple[str, ...]:
        """Return the files that were read."""
        return self._facts.sources

    @property
    def notes(self) -> tuple[str, ...]:
        """Return the facts worth printing in a summary."""
        return self._facts.notes

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self._spool)

    def rows(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return samples ``lo`` to ``hi`` (exclusive): stamps, accel and gyro."""
        part = self._spool.read(lo, hi)
        return (np.ascontiguousarray(part['t']), np.ascontiguousarray(part['a']),
                np.ascontiguousarray(part['g']))

    def median_interval_ns(self) -> float | None:
        """Return the median sample interval, ns (None below two samples)."""
        return self._median

    def facts(self) -> RecordingFacts:
        """Return what the summary says of the recording."""
        return self._facts

    def with_note(self, note: str) -> SpooledRecording:
        """Return the same recording (the same spool) with ``note`` added to its notes."""
        facts = dataclasses.replace(self._facts, notes=self._facts.notes + (note,))
        return SpooledRecording(self._spool, facts, self._median)

    @property
    def spool(self) -> Spool:
        """Return the spool holding the samples."""
        return self._spool

    def close(self) -> None:
        """Remove the samples from disk."""
        self._spool.close()
