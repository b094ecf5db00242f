"""
``sensor_msgs/msg/Imu`` payloads decoded with numpy, many at once (no per-message objects).

For one ``frame_id`` every Imu payload has the same CDR layout, so payloads of one length and
one frame id are rows of one array, and each field is a column. :func:`decode_imu_payloads`
takes the raw payloads rosbags' reader yields (the bag reader hands it a chunk of messages at
a time), decodes those that fit the first one's layout and says which did not: the caller has
rosbags deserialise those. See docs/recordings.md, *Message layouts*.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from imu_planar_odom.io.cdr import align
import numpy as np

#: float64 fields after the frame id: orientation 4, its covariance 9, angular velocity 3,
#: its covariance 9, linear acceleration 3, its covariance 9.
FLOATS = 37
_GYRO, _GYRO_COV, _ACCEL, _ACCEL_COV, _ORI_COV = 13, 16, 25, 28, 4


def payload_size(frame_id: bytes) -> int:
    """Return the payload length of an Imu with ``frame_id`` (bytes, no NUL), header incl."""
    return 4 + align(12 + len(frame_id) + 1, 8) + 8 * FLOATS


@dataclass(frozen=True)
class DecodedImu:
    """
    The payloads that fit the layout, decoded.

    :param index: (K,) positions in the input of the decoded payloads, increasing.
    :param stamp_ns: (K,) ``header.stamp``, ns.
    :param accel: (K, 3) ``linear_acceleration``, m/s²; ``gyro`` (K, 3) rad/s.
    :param covariances: (accel, gyro, orientation) 3x3 covariances of the first decoded one.
    :param frame_id: the frame id they share.
    :param rest: positions of the payloads left to rosbags' deserialiser.
    """

    index: np.ndarray
    stamp_ns: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    covariances: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    frame_id: str
    rest: np.ndarray


def decode_imu_payloads(payloads: Sequence[bytes]) -> DecodedImu:
    """
    Decode the Imu payloads that share the first one's length, endianness and frame id.

    :param payloads: serialised ``sensor_msgs/msg/Imu`` messages (CDR, with the 4-byte
        encapsulation header), as a bag stores them.
    :returns: the decoded ones and the positions of the others.
    """
    n = len(payloads)
    if n == 0:
        return _nothing(0)
    size = len(payloads[0])
    sizes = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=n)
    same = np.flatnonzero(sizes == size)
    if size == 0:
        return _nothing(n)
    rows = np.frombuffer(b''.join(payloads[i] for i in same), dtype=np.uint8).reshape(-1, size)
    d = _decode_rows(rows)
    fits = np.zeros(n, dtype=bool)
    fits[same[d.index]] = True
    return replace(d, index=np.flatnonzero(fits), rest=np.flatnonzero(~fits))


def _nothing(n: int) -> DecodedImu:
    """Return a result that decoded none of ``n`` payloads."""
    empty = np.zeros(0, dtype=np.int64)
    return DecodedImu(empty, empty, np.zeros((0, 3)), np.zeros((0, 3)), None, '',
                      np.arange(n, dtype=np.int64))


def _decode_rows(rows: np.ndarray) -> DecodedImu:
    """
    Decode Imu payloads of one size, one per row, that share the first row's layout.

    :param rows: (N, size) uint8: serialised ``sensor_msgs/msg/Imu`` messages (CDR, with the
        4-byte encapsulation header) of one length.
    :returns: the decoded rows (``index`` into ``rows``) and the positions of the others
        (another endianness or frame id, or a length field that does not fit the size).
    """
    n, size = rows.shape if rows.ndim == 2 else (0, 0)
    if n == 0:
        return _nothing(0)
    first = rows[0]
    ok = size >= 16 and first[0] == 0 and first[1] in (0, 1)
    if ok:
        big = first[1] == 0
        u32 = '>u4' if big else '<u4'
        length = int(np.ascontiguousarray(first[12:16]).view(u32)[0])
        ok = length >= 1 and size == 4 + align(12 + length, 8) + 8 * FLOATS
    if not ok:
        return _nothing(n)
    # Same encapsulation, length field and frame id bytes as the first payload.
    fixed = np.concatenate([np.arange(0, 4), np.arange(12, 16 + length)])
    fits = (rows[:, fixed] == first[fixed]).all(axis=1)
    if fits.all():
        index = np.arange(n, dtype=np.int64)
        rest = np.zeros(0, dtype=np.int64)
    else:
        index, rest = np.flatnonzero(fits), np.flatnonzero(~fits)
        rows = rows[fits]
    start = 4 + align(12 + length, 8)
    f64 = np.dtype('>f8' if big else '<f8')

    def floats(first: int, count: int) -> np.ndarray:
        """Return float64 fields ``first`` .. ``first + count`` of every row, (K, count)."""
        lo = start + 8 * first
        block = np.ascontiguousarray(rows[:, lo:lo + 8 * count])
        return block.view(f64).reshape(-1, count).astype(np.float64, copy=False)

    i32, ui32 = np.dtype('>i4' if big else '<i4'), np.dtype(u32)
    sec = np.ascontiguousarray(rows[:, 4:8]).view(i32).reshape(-1).astype(np.int64)
    nsec = np.ascontiguousarray(rows[:, 8:12]).view(ui32).reshape(-1).astype(np.int64)
    frame = bytes(rows[0, 16:16 + length - 1]).decode('utf-8', errors='replace')
    c0 = np.frombuffer(bytes(rows[0, start:]), dtype=f64).astype(np.float64)
    covs = (c0[_ACCEL_COV:_ACCEL_COV + 9].reshape(3, 3).copy(),
            c0[_GYRO_COV:_GYRO_COV + 9].reshape(3, 3).copy(),
            c0[_ORI_COV:_ORI_COV + 9].reshape(3, 3).copy())
    return DecodedImu(index, sec * 1_000_000_000 + nsec, floats(_ACCEL, 3), floats(_GYRO, 3),
                      covs, frame, rest)
