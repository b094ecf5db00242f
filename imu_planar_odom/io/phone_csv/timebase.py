"""
Anchors of relative time bases: where time 0 of an export lies on the UTC epoch.

Exports that give an absolute start (phyphox ``meta/time.csv``, SensorLog's ``loggingTime``)
are anchored there; otherwise at the caller's ``start_time_ns``; otherwise at the file's
modification time. Each anchor carries a sentence for :attr:`ImuRecording.time_base`.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone

from imu_planar_odom.io.phone_csv.inputs import Source


@dataclass(frozen=True)
class Anchor:
    """
    UTC epoch time of an export's relative time 0.

    :param ns: UTC epoch nanoseconds of relative time 0.
    :param description: how it was found, as a clause for ``time_base``.
    """

    ns: int
    description: str


def format_utc(ns: int) -> str:
    """
    Return UTC epoch nanoseconds as ISO 8601 with milliseconds, e.g. ``2025-06-29T18:54Z``.

    A time no ``datetime`` holds (before year 1 or after 9999) is written as ``out of range``.
    """
    try:
        dt = datetime.fromtimestamp(ns // 1_000_000_000, tz=timezone.utc)
    except (OverflowError, OSError, ValueError):
        return 'out of range'
    ms = (ns % 1_000_000_000) // 1_000_000
    return dt.strftime('%Y-%m-%dT%H:%M:%S') + f'.{ms:03d}Z'


def fallback_anchor(start_time_ns: int | None, source: Source, what: str) -> Anchor:
    """
    Return the anchor for an export without an absolute start.

    :param start_time_ns: the caller's start time, UTC epoch ns, or ``None``.
    :param source: the file whose modification time is used when ``start_time_ns`` is None.
    :param what: the relative clock, e.g. ``'phyphox time (s since start)'``.
    """
    if start_time_ns is not None:
        return Anchor(int(start_time_ns), f'{what} anchored at the given start time '
                      f'{format_utc(int(start_time_ns))} (the export gives no absolute start)')
    return Anchor(int(source.mtime_ns), f'{what} anchored at the modification time of '
                  f'{source.label} ({format_utc(int(source.mtime_ns))}), since the export '
                  'gives no absolute start and no start time was given')


def absolute(description: str) -> Anchor:
    """Return the null anchor of an export whose stamps are already UTC epoch times."""
    return Anchor(0, description)
