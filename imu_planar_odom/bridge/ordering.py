"""
Sensor Logger batches back in ``messageId`` order: repeated ones dropped, late ones awaited.

:class:`MessageOrder` holds a batch until the ids before it arrive or ``wait_ns`` has passed,
and counts what it drops or gives up; the rules: docs/phone_bridge.md, *Batch order*.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar('T')

#: Released ids remembered to tell a repeat from a batch given up.
REMEMBER = 4096


class MessageOrder(Generic[T]):
    """
    Release items in ``messageId`` order; see the module docstring.

    :param wait_ns: how long a held batch waits for a missing earlier id, ns (0: never).
    """

    def __init__(self, wait_ns: int) -> None:
        self.wait_ns = int(wait_ns)
        self._counts = dict.fromkeys(('duplicate', 'too_late', 'missing', 'reordered'), 0)
        self.reset()

    def reset(self) -> None:
        """Forget the session: the next batch's id is the start."""
        self._next: int | None = None
        self._held: dict[int, tuple[int, T]] = {}
        self._released: set[int] = set()
        self._released_order: deque[int] = deque()

    def offer(self, message_id: int, item: T, arrival_ns: int) -> list[T]:
        """
        Take one batch; return the batches now released, in id order (maybe none).

        :param message_id: its ``messageId``.
        :param item: what to release.
        :param arrival_ns: when it arrived, any monotonic clock, ns.
        """
        if self._next is None:
            self._next = message_id
        if message_id in self._released or message_id in self._held:
            self._counts['duplicate'] += 1
            return []
        if message_id < self._next:
            self._counts['too_late'] += 1
            return []
        self._held[message_id] = (arrival_ns, item)
        if message_id > self._next:
            self._counts['reordered'] += 1
        return self._release()

    def due(self, now_ns: int) -> list[T]:
        """Give up missing ids that held batches have waited ``wait_ns`` for; release."""
        if not self._held:
            return []
        oldest = min(a for a, _ in self._held.values())
        if now_ns - oldest < self.wait_ns:
            return []
        first = min(self._held)
        self._counts['missing'] += first - self._next
        self._next = first
        return self._release()

    def _release(self) -> list[T]:
        """Release the held batches from the next expected id on, while consecutive."""
        out = []
        while self._next in self._held:
            out.append(self._held.pop(self._next)[1])
            self._remember(self._next)
            self._next += 1
        return out

    def _remember(self, message_id: int) -> None:
        """Keep ``message_id`` among the released (the last :data:`REMEMBER`)."""
        self._released.add(message_id)
        self._released_order.append(message_id)
        if len(self._released_order) > REMEMBER:
            self._released.discard(self._released_order.popleft())

    def counts(self) -> dict[str, int]:
        """Return the counters by name (duplicate, too_late, missing, reordered)."""
        return dict(self._counts)
