"""
The ``nav_msgs/Path`` kept serialised: publishing it costs a copy, not a conversion.

The node publishes it and ``track`` writes it to its bag, with the same thinning rule.

rclpy converts every ``PoseStamped`` of a Path from Python to C at each publish: about 3.4 µs a
pose, 34 ms for a 10 000-pose Path, 170 ms of CPU per second at the default 5 Hz. Most poses of
the node's Path never change once appended, so :class:`PathBuffer` keeps each one as its CDR
record (packed once, when it is appended) and :meth:`PathBuffer.serialize` joins header and
records into the bytes that ``Publisher.publish`` sends as they are (rclpy's ``publish_raw``).
The poses a stop corrects (the newest ones) are rewritten in place, x and y only
(:meth:`PathBuffer.move`).

The CDR layout (XCDR1, little endian) and its test: see docs/recordings.md, *Message layouts*.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Sequence
import math
import struct

from imu_planar_odom.io.cdr import align, ENCAPSULATION_LE
import numpy as np


def capped(poses: list, max_poses: int) -> list:
    """
    Return ``poses`` with fewer than ``max_poses`` entries (one place stays for the current pose).

    Drops every second pose, keeping the first and the newest, until it fits: O(1) amortised
    per appended pose, and the path still spans the whole run, coarser.
    """
    while len(poses) >= max_poses and len(poses) > 2:
        poses = poses[:-1:2] + [poses[-1]]
    return poses


class PathBuffer:
    """
    The poses of a Path in ``frame_id``, as CDR records; see the module docstring.

    :param frame_id: the frame of the Path and of every pose (``odom_frame``).
    """

    def __init__(self, frame_id: str) -> None:
        self.frame_id = frame_id
        self._frame = frame_id.encode() + b'\x00'
        size = len(self._frame)
        self._pad = align(12 + size, 8) - (12 + size)
        self._fmt = struct.Struct(f'<iII{size}s{self._pad}x7d')
        self.record_size = self._fmt.size
        head_end = align(12 + size, 4)
        self._head = struct.Struct(f'<iII{size}s{head_end - 12 - size}xI')
        first = head_end + 4  # offset of the first record
        pad0 = align(first + 12 + size, 8) - (first + 12 + size)
        # The first record's padding differs by this many bytes from the others' (0 or 4).
        self._first_shift = pad0 - self._pad
        self._rows = np.zeros((16, self.record_size), dtype=np.uint8)
        #: The records as little-endian doubles (a view): x and y are columns ``_x``, ``_x + 1``.
        self._doubles = self._rows.view('<f8')
        self._x = (12 + size + self._pad) // 8
        #: The stamps of the poses, ns, in the records' order (ascending as appended).
        self._stamps = np.zeros(16, dtype=np.int64)
        self._n = 0
        #: How many times the cap thinned the poses (0: never full yet).
        self.caps = 0

    def __len__(self) -> int:
        """Return the number of poses."""
        return self._n

    def clear(self) -> None:
        """Forget every pose."""
        self._n = 0

    def record(self, stamp_ns: int, x: float, y: float, yaw: float) -> bytes:
        """Return the CDR record of one pose (stamp ns; x, y m; yaw rad about +z)."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self._fmt.pack(sec, nsec, len(self._frame), self._frame, x, y, 0.0, 0.0, 0.0,
                              math.sin(0.5 * yaw), math.cos(0.5 * yaw))

    def append(self, stamp_ns: int, x: float, y: float, yaw: float) -> None:
        """Append one pose (stamp ns; x, y m in ``frame_id``; yaw rad about +z)."""
        if self._n == self._rows.shape[0]:
            self._rows = np.concatenate([self._rows, np.zeros_like(self._rows)])
            self._doubles = self._rows.view('<f8')
            self._stamps = np.concatenate([self._stamps, np.zeros_like(self._stamps)])
        self._rows[self._n] = np.frombuffer(self.record(stamp_ns, x, y, yaw), dtype=np.uint8)
        self._stamps[self._n] = stamp_ns
        self._n += 1

    @property
    def last_stamp_ns(self) -> int | None:
        """Return the newest pose's stamp, ns, or None without poses."""
        return int(self._stamps[self._n - 1]) if self._n else None

    @property
    def last_xy(self) -> tuple[float, float] | None:
        """Return x, y (m) of the newest pose, or None without poses."""
        if not self._n:
            return None
        row = self._doubles[self._n - 1]
        return float(row[self._x]), float(row[self._x + 1])

    def move(self, stamp_ns: Sequence[int], xy: Sequence[complex]) -> int:
        """
        Set x, y of the poses stamped as one of ``stamp_ns`` to its ``xy``; keep their yaw.

        Poses are matched by exact stamp; stamps without a pose are skipped (the Path keeps a
        thinned subset). Only the poses from the first stamp given on are visited (a binary
        search finds it): the cost grows with the poses in that range, not with the Path.

        :param stamp_ns: ascending stamps, ns.
        :param xy: the new positions (x + i·y, m), one per stamp.
        :returns: the number of poses moved.
        """
        n = self._n
        m = len(stamp_ns)
        if not n or not m:
            return 0
        k = int(np.searchsorted(self._stamps[:n], stamp_ns[0]))
        doubles = self._doubles
        x = self._x
        moved = 0
        at = 0
        for j, t in enumerate(self._stamps[k:n].tolist(), k):
            at = bisect_left(stamp_ns, t, at)
            if at == m:
                break
            if stamp_ns[at] == t:
                z = xy[at]
                doubles[j, x] = z.real
                doubles[j, x + 1] = z.imag
                moved += 1
        return moved

    def cap(self, max_poses: int) -> None:
        """
        Drop every second pose, keeping the first and the newest, while ``max_poses`` or more.

        The rule of :func:`capped`, applied to the records: one place stays free for the
        current pose, and the path still spans the whole run, coarser.
        """
        n = self._n
        if n < max_poses or n <= 2:
            return
        keep = np.asarray(capped(list(range(n)), max_poses))
        self._rows[:keep.size] = self._rows[keep]
        self._stamps[:keep.size] = self._stamps[keep]
        self._n = int(keep.size)
        self.caps += 1

    def serialize(self, stamp_ns: int, extra: bytes = b'') -> bytes:
        """
        Return the serialised Path: header stamped ``stamp_ns``, the poses, then ``extra``.

        :param extra: one more record (:meth:`record`), e.g. the current pose, or nothing.
        """
        n = self._n + (1 if extra else 0)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        head = ENCAPSULATION_LE + self._head.pack(sec, nsec, len(self._frame), self._frame, n)
        body = self._rows[:self._n].tobytes() + extra
        if n == 0 or self._first_shift == 0:
            return head + body
        cut = 12 + len(self._frame)
        first = body[:cut] + b'\x00' * (self._pad + self._first_shift) + body[
            cut + self._pad:self.record_size]
        return head + first + body[self.record_size:]


def pose_count(data: bytes) -> int:
    """Return the number of poses in a serialised Path (CDR, little endian), unparsed."""
    size = struct.unpack_from('<I', data, 4 + 8)[0]
    return struct.unpack_from('<I', data, 4 + align(12 + size, 4))[0]
