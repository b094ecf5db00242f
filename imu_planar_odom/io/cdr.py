"""CDR rules for the payloads packed or decoded here (XCDR1, as rosbag2 stores them)."""

from __future__ import annotations

#: The encapsulation header of a little-endian CDR payload (byte 1: 1 little, 0 big endian).
ENCAPSULATION_LE = b'\x00\x01\x00\x00'


def align(offset: int, n: int) -> int:
    """
    Return ``offset`` rounded up to a multiple of ``n``.

    CDR aligns each primitive to its own size, counted from the byte after the 4-byte
    encapsulation header.
    """
    return (offset + n - 1) // n * n
