"""
:func:`~.merge.build_recording` and :func:`~.merge.add_streams` over streams kept on disk.

The same rules, a chunk of the base stream (the gyroscope's, or the linear accelerometer's) at
a time: the other stream is read alongside it, a window that covers the chunk's stamps plus
the sample before and the one after, so each interpolation (:func:`numpy.interp`, times
relative to the other stream's first stamp) and each hole test sees the same two neighbours
it sees over the whole stream. The counts behind the notes are summed chunk by chunk and the
median periods come from :func:`~imu_planar_odom.io.chunked_median.chunked_median`, so the
result equals the in-memory merge, samples and notes, bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from imu_planar_odom.io.chunked_median import chunked_median
from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv.merge import MERGE_CHOICE
from imu_planar_odom.io.phone_csv.spooled_stream import SpooledStream, STREAM_ROW
from imu_planar_odom.io.recording import GAP_FACTOR, GapStats, RecordingFacts
from imu_planar_odom.io.spool import intervals, MERGED_ROW, Spool, SpoolArena, SpooledRecording
import numpy as np


class _Window:
    """
    The other stream's samples around one base stamp, read in order.

    It holds at most one chunk of the other stream and the row before it, whatever the gap
    between two base stamps: rows are dropped as soon as a later base stamp is asked for.
    """

    def __init__(self, stream: SpooledStream) -> None:
        self._chunks = stream.chunks()
        self.end = False
        self.t = np.zeros(0, dtype=np.int64)
        self.v = np.zeros((0, 3))

    def _trim(self, lo: int) -> None:
        """Drop the rows before the last one at or before ``lo``."""
        k = max(int(np.searchsorted(self.t, lo, side='right')) - 1, 0)
        if k:
            self.t, self.v = self.t[k:], self.v[k:]

    def cover(self, lo: int) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the samples from the last one at or before ``lo`` on.

        They end past ``lo`` (every stamp from ``lo`` up to the last sample but one lies
        between two of them), or with the stream's last sample (:attr:`end`).
        """
        self._trim(lo)
        while not self.end and (self.t.size == 0 or self.t[-1] <= lo):
            more = next(self._chunks, None)
            if more is None:
                self.end = True
                break
            self.t = np.concatenate([self.t, more[0]])
            self.v = np.concatenate([self.v, more[1]])
            self._trim(lo)
        return self.t, self.v


def _interpolate(other: SpooledStream, t: np.ndarray, v: np.ndarray,
                 stamp: np.ndarray) -> np.ndarray:
    """Return :func:`~.merge.interpolate` of ``other`` at ``stamp``, from its window t, v."""
    if len(other) == 1:
        return np.repeat(v[:1], stamp.shape[0], axis=0)
    src = (t - other.first_ns).astype(np.float64)
    dst = (stamp - other.first_ns).astype(np.float64)
    return np.column_stack([np.interp(dst, src, v[:, k]) for k in range(3)])


def _in_holes(t: np.ndarray, stamp: np.ndarray, period_ns: float | None) -> np.ndarray:
    """Return :func:`~.merge.inside_holes` for ``stamp`` inside the window ``t``."""
    if period_ns is None or t.shape[0] < 2:
        return np.zeros(stamp.shape[0], dtype=bool)
    in_hole = np.zeros(t.shape[0], dtype=bool)
    in_hole[:-1] = np.diff(t) > GAP_FACTOR * period_ns
    if not in_hole.any():
        return np.zeros(stamp.shape[0], dtype=bool)
    k = np.clip(np.searchsorted(t, stamp, side='right') - 1, 0, t.shape[0] - 1)
    return in_hole[k] & (stamp != t[k])


def _no_overlap(base: SpooledStream, other: SpooledStream) -> InputError:
    """Return :func:`~.merge.overlap`'s error for streams that do not overlap."""
    return InputError(base.label, f'the {base.sensor} ({base.first_ns}..{base.last_ns} ns) and '
                      f'the {other.sensor} of {other.label} ({other.first_ns}..'
                      f'{other.last_ns} ns) do not overlap in time: expected both sensors '
                      'from the same recording')


def _aligned(base: SpooledStream, other: SpooledStream, period_ns: float | None
             ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """
    Yield, per base chunk, its stamps and values, the span mask, the kept mask and ``other``.

    ``other`` is interpolated at the kept stamps: inside its span and, with ``period_ns``,
    not strictly inside one of its holes.
    """
    window = _Window(other)
    for stamps, values in base.chunks():
        span = (stamps >= other.first_ns) & (stamps <= other.last_ns)
        inside = np.flatnonzero(span)
        mask = span.copy()
        parts: list[np.ndarray] = []
        j = 0
        while j < inside.size:
            # The window covers the stamps from inside[j] to just before its last sample.
            t, v = window.cover(int(stamps[inside[j]]))
            stop = inside.size if window.end else max(
                j + 1, int(np.searchsorted(stamps[inside], t[-1], side='left')))
            here = inside[j:stop]
            kept = here[~_in_holes(t, stamps[here], period_ns)]
            mask[here] = False
            mask[kept] = True
            parts.append(_interpolate(other, t, v, stamps[kept]))
            j = stop
        yield stamps, values, span, mask, (np.concatenate(parts) if parts
                                           else np.zeros((0, 3)))


def add_spooled(base: SpooledStream, other: SpooledStream, sensor: str,
                spools: SpoolArena) -> tuple[SpooledStream, str]:
    """
    Return ``base + other`` on ``base``'s stamps, like :func:`~.merge.add_streams`.

    :raises InputError: the streams do not overlap in time.
    """
    spool = spools.new(STREAM_ROW)
    outside = 0
    for stamps, values, span, _, interpolated in _aligned(base, other, None):
        outside += int(span.size - np.count_nonzero(span))
        rows = np.empty(interpolated.shape[0], dtype=STREAM_ROW)
        rows['t'] = stamps[span]
        rows['v'] = values[span] + interpolated
        spool.append(rows)
    if not len(spool):
        raise _no_overlap(base, other)
    note = (f"{sensor} = {base.label} + {other.label} (interpolated onto the first file's "
            f'stamps; {outside} samples outside the overlap dropped)')
    return SpooledStream(sensor, base.label, spool, base.duplicates,
                         base.notes + other.notes), note


def _stamps(merged: Spool) -> Iterator[np.ndarray]:
    """Yield the stamps of the merged samples in chunks, int64 ns."""
    for part in merged.chunks():
        yield np.ascontiguousarray(part['t'])


def _gap_stats(merged: Spool, first_ns: int, median: float | None) -> GapStats:
    """Return :func:`~imu_planar_odom.io.recording.gap_stats` of the merged samples."""
    n = len(merged)
    if n < 3 or median is None or median <= 0:
        return GapStats(0, median if n >= 3 and median is not None else 0.0, 0, 0)
    count, largest, at = 0, -1, 0
    for starts, dt in intervals(_stamps(merged)):
        count += int(np.count_nonzero(dt > GAP_FACTOR * median))
        k = int(np.argmax(dt))
        if int(dt[k]) > largest:
            largest, at = int(dt[k]), int(starts[k]) - first_ns
    if not count:
        return GapStats(0, median, 0, 0)
    return GapStats(count, median, largest, at)


def build_spooled(fmt: str, accel: SpooledStream, gyro: SpooledStream, anchor: str,
                  sources: Sequence[str], notes: Sequence[str] = (), *,
                  spools: SpoolArena) -> SpooledRecording:
    """
    Merge two spooled streams into a :class:`SpooledRecording`, like ``build_recording``.

    :param fmt: the ``source_format``.
    :param accel: specific force, m/s², phone frame (+9.81 on z face-up).
    :param gyro: angular rate, rad/s, phone frame.
    :param anchor: how the stamps were made absolute, a clause for ``time_base``.
    :param sources: the files read.
    :param notes: reader notes; merge notes are appended.
    :param spools: where the merged samples are spooled.
    :raises InputError: the two streams do not overlap in time.
    """
    merged = spools.new(MERGED_ROW)
    before = after = holes = 0
    for g_t, g_v, span, mask, acc in _aligned(gyro, accel, accel.median_period()):
        before += int(np.count_nonzero(g_t < accel.first_ns))
        after += int(np.count_nonzero(g_t > accel.last_ns))
        holes += int(np.count_nonzero(span & ~mask))
        rows = np.empty(acc.shape[0], dtype=MERGED_ROW)
        rows['t'] = g_t[mask]
        rows['a'] = acc
        rows['g'] = g_v[mask]
        merged.append(rows)
    if before + after == len(gyro):
        raise _no_overlap(gyro, accel)
    n = len(merged)
    first = merged.read(0, 1)['t'] if n else np.zeros(1, dtype=np.int64)
    last = merged.read(n - 1, n)['t'] if n else np.zeros(1, dtype=np.int64)
    median = chunked_median(lambda: (dt for _, dt in intervals(_stamps(merged)))) \
        if n >= 2 else None
    gaps = _gap_stats(merged, int(first[0]), median)
    out = list(dict.fromkeys([*notes, *accel.notes, *gyro.notes]))
    for s in (accel, gyro):
        if s.duplicates:
            out.append(f'dropped {s.duplicates} {s.sensor} rows repeating the previous stamp '
                       f'({s.label})')
    if before or after:
        out.append(f'kept the overlap of both sensors: dropped {before} gyroscope samples before '
                   f'the first and {after} after the last accelerometer sample')
    if holes:
        out.append(f'dropped {holes} gyroscope samples that fall in gaps of the '
                   f'accelerometer ({accel.label}) rather than interpolate across them')
    gap = gaps.note()
    if gap:
        out.append(gap)
    facts = RecordingFacts(samples=n, first_ns=int(first[0]), last_ns=int(last[0]), gaps=gaps,
                           source_format=fmt, time_base=f'{MERGE_CHOICE}; {anchor}.',
                           sources=tuple(dict.fromkeys(sources)), notes=tuple(out))
    return SpooledRecording(merged, facts, median)
