"""
phyphox's experiment time to UTC epoch ns, by the START events of ``/time`` or by arrival.

:class:`TimeBase` stamps with the CSV reader's arithmetic
(:mod:`imu_planar_odom.io.phone_csv.phyphox`), or anchors an app without ``/time`` at the
arrival of an answer. The rules: docs/phyphox_protocol.md, *Stamps*.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable, Sequence

from imu_planar_odom.bridge.phyphox_protocol import Row, TimeEvent
from imu_planar_odom.bridge.pipeline import Sample


def start_anchor_ns(event: TimeEvent) -> int:
    """
    Return the UTC epoch ns of experiment time 0 by one START event.

    ``int(round(systemTime·1e9)) − int(round(experimentTime·1e9))``, as the CSV reader
    anchors ``meta/time.csv``.
    """
    return int(round(event.system_time * 1e9)) - int(round(event.experiment_time * 1e9))


class TimeBase:
    """
    Experiment time to UTC epoch ns: segments ``(from experiment time, anchor ns)``.

    From ``/time``: one segment per START event. Without it (:meth:`add_arrival_anchor`): one
    per (re)start, anchored at an arrival time.

    :param events: the ``/time`` events, or None for an app without ``/time``.
    """

    def __init__(self, events: Sequence[TimeEvent] | None) -> None:
        self.events = None if events is None else list(events)
        self._from: list[float] = []
        self._anchor: list[int] = []
        self._paused_at: float | None = None
        for e in self.events or []:
            if e.event == 'START':
                self._from.append(e.experiment_time)
                self._anchor.append(start_anchor_ns(e))
                self._paused_at = None
            elif e.event == 'PAUSE' and self._from:
                self._paused_at = e.experiment_time

    @property
    def from_arrival(self) -> bool:
        """Whether the app has no ``/time`` and arrival times anchor the stamps."""
        return self.events is None

    @property
    def first_start(self) -> TimeEvent | None:
        """Return the first START event (it identifies a measurement), or None."""
        return next((e for e in self.events or [] if e.event == 'START'), None)

    def add_arrival_anchor(self, t_from: float, t_newest: float, arrival_ns: int) -> int:
        """
        Anchor the times from ``t_from`` on so that ``t_newest`` maps to ``arrival_ns``.

        :returns: the anchor, UTC epoch ns of experiment time 0.
        """
        anchor = int(arrival_ns) - int(round(t_newest * 1e9))
        self._from.append(t_from)
        self._anchor.append(anchor)
        return anchor

    def covers(self, t: float) -> bool:
        """Whether ``t`` has a START at or before it and is not past a PAUSE after that."""
        return bool(self._from) and (self._paused_at is None or t <= self._paused_at)

    def anchor_ns(self, t: float) -> int | None:
        """Return the anchor of the latest segment starting at or before ``t`` (or the first)."""
        if not self._from:
            return None
        return self._anchor[max(bisect_right(self._from, t) - 1, 0)]

    def stamp_ns(self, t: float) -> int:
        """
        Return the UTC epoch ns of experiment time ``t`` (s): ``anchor_ns(t) + round(t·1e9)``.

        :raises RuntimeError: no segment yet.
        """
        anchor = self.anchor_ns(t)
        if anchor is None:
            raise RuntimeError('no time reference yet')
        return anchor + int(round(t * 1e9))

    def stamp_rows(self, rows: Iterable[Row], last_ns: int | None) -> tuple[list[Sample], int]:
        """
        Stamp rows in order, dropping each whose stamp is not after the one before.

        :param rows: ``(t, x, y, z)``: experiment time, s; m/s² or rad/s, phone frame.
        :param last_ns: the stamp of the sensor's previous sample, UTC epoch ns, or None.
        :returns: the samples ``(UTC epoch ns, x, y, z)`` and the number of rows dropped.
        :raises RuntimeError: no segment yet.
        """
        out: list[Sample] = []
        last = last_ns
        dropped = 0
        for t, x, y, z in rows:
            ns = self.stamp_ns(t)
            if last is not None and ns <= last:
                dropped += 1
                continue
            out.append((ns, x, y, z))
            last = ns
        return out, dropped
