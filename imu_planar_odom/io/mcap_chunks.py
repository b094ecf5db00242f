"""
The message records of an indexed MCAP file, read chunk by chunk into numpy arrays.

rosbags' reader yields one ``(connection, time, bytes)`` tuple per message, and at 100 Hz for
an hour that loop alone costs more than the rest of ``track``. Here rosbags' own MCAP reader
(:class:`rosbags.rosbag2.storage_mcap.McapReader`) still opens the file, checks the magic and
the footer and reads the summary (schemas, channels, chunk index); only the records inside each
chunk are walked here, after rosbags' ``decompress`` (which also checks the chunk's CRC).

A chunk holds records ``opcode (u8), length (u64 LE), body``; a message body is ``channel id
(u16), sequence (u32), log time (u64), publish time (u64), data``. A recorder writes one
topic's messages back to back with the same length, so runs of records with the same 11-byte
prefix (opcode, length, channel) are taken with one numpy gather; anything else is stepped over
one record at a time. The result is the messages of the wanted channels in file order, which
a stable sort by log time turns into rosbags' order.

:func:`iter_channel_payloads` yields them one chunk at a time, so memory stays that of a
chunk; :func:`is_indexed_mcap` says whether a storage is something this fast path covers (an
MCAP file with a chunk index): for anything else the caller uses rosbags' iteration.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
import struct
from typing import Any

import numpy as np

#: MCAP opcode of a Message record.
OP_MESSAGE = 0x05
#: Opcode, record length and channel id: the bytes a run of one topic's messages shares.
_PREFIX = 11
#: Channel id, sequence, log time, publish time: the message header after the record length.
_MSG_HEADER = 22
#: Candidates checked at once when looking for a run of same-prefix records.
_PROBE = 64
_U8Q = struct.Struct('<BQ')
_H = struct.Struct('<H')


@dataclass(frozen=True)
class ChannelPayloads:
    """
    The messages of some channels, in file order.

    :param log_time_ns: (N,) int64 log (receive) time of each message, ns.
    :param rows: (N, size) uint8, one payload per row, when every payload has one size
        (possibly a read-only view into the chunk, valid while the chunk is); else ``None``.
    :param payloads: the payloads as bytes when their sizes differ; else ``None``.
    """

    log_time_ns: np.ndarray
    rows: np.ndarray | None
    payloads: list[bytes] | None

    def __len__(self) -> int:
        """Return the number of messages."""
        return int(self.log_time_ns.shape[0])

    def payload(self, i: int) -> bytes:
        """Return the payload of message ``i`` as bytes."""
        if self.rows is not None:
            return self.rows[i].tobytes()
        assert self.payloads is not None
        return self.payloads[i]


def _chunk_data(storage: Any, chunk: Any) -> bytes:
    """Return the decompressed records of one chunk (CRC checked by rosbags)."""
    from rosbags.rosbag2.storage_mcap import decompress, read_exact
    bio = storage.bio
    bio.seek(chunk.chunk_start_offset + 9 + 24)
    crc = struct.unpack('<I', read_exact(bio, 4))[0]
    bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
    data = read_exact(bio, chunk.compressed_size)
    return decompress(data, chunk.compression, chunk.uncompressed_size, crc)


def _walk(data: bytes, channels: frozenset[int]) -> list[tuple[int, int, int]]:
    """
    Return the wanted messages of ``data`` as runs of back-to-back records of one length.

    :returns: ``(offset, count, length)`` per run: the first record's offset in ``data``, the
        number of records, and the record length (the u64 after the opcode); the records of a
        run follow each other every ``9 + length`` bytes.
    """
    u8 = np.frombuffer(data, dtype=np.uint8)
    size = len(data)
    runs: list[tuple[int, int, int]] = []
    pos = 0
    while pos < size:
        if pos + 9 > size:
            raise ValueError(f'truncated record header at chunk offset {pos}')
        op, length = _U8Q.unpack_from(data, pos)
        end = pos + 9 + length
        if end > size:
            raise ValueError(f'record of {length} bytes at chunk offset {pos} overruns the '
                             f'chunk of {size} bytes')
        if op != OP_MESSAGE or length < _MSG_HEADER or \
                _H.unpack_from(data, pos + 9)[0] not in channels:
            pos = end
            continue
        stride = 9 + length
        room = (size - pos) // stride
        run = 1
        if room > 1:
            head = u8[pos:pos + _PREFIX]
            probe = min(room, _PROBE)
            while True:
                at = pos + stride * np.arange(run, probe, dtype=np.int64)
                same = (u8[at[:, None] + np.arange(_PREFIX)] == head).all(axis=1)
                bad = np.flatnonzero(~same)
                if bad.size:
                    run += int(bad[0])
                    break
                run = probe
                if probe == room:
                    break
                probe = room
        runs.append((pos, run, length))
        pos += stride * run
    return runs


def _strided(u8: np.ndarray, offset: int, count: int, stride: int, width: int) -> np.ndarray:
    """Return a read-only (count, width) view of ``u8``: rows ``stride`` bytes apart."""
    return np.lib.stride_tricks.as_strided(u8[offset:], shape=(count, width),
                                           strides=(stride, 1), writeable=False)


def is_indexed_mcap(storage: Any) -> bool:
    """Return True when ``storage`` is an open rosbags MCAP reader with a chunk index."""
    from rosbags.rosbag2.storage_mcap import McapReader
    return isinstance(storage, McapReader) and bool(storage.chunks) and storage.bio is not None


def iter_channel_payloads(storage: Any, channel_ids: Collection[int]
                          ) -> Iterator[ChannelPayloads]:
    """
    Yield the messages of ``channel_ids`` in an open rosbags MCAP storage, chunk by chunk.

    Only one chunk's records are held at a time. Chunks without those channels are skipped
    unread (the chunk index counts the messages of each channel).

    :param storage: an open :class:`rosbags.rosbag2.storage_mcap.McapReader` for which
        :func:`is_indexed_mcap` holds.
    :param channel_ids: the MCAP channel ids (rosbags' ``Connection.id`` of that storage).
    :returns: per chunk with such messages, their log times and payloads in file order.
    :raises ValueError: a chunk whose records do not add up; rosbags' ReaderError on a bad
        chunk (compression, size, CRC); OSError.
    """
    wanted = frozenset(int(c) for c in channel_ids)
    for chunk in storage.chunks:
        if not any(cid in wanted for cid in chunk.channel_count):
            continue
        data = _chunk_data(storage, chunk)
        u8 = np.frombuffer(data, dtype=np.uint8)
        runs = _walk(data, wanted)
        if not runs:
            continue
        log_time = np.concatenate([
            np.ascontiguousarray(_strided(u8, pos + 9 + 6, count, 9 + length, 8)).view('<i8')
            .reshape(-1) for pos, count, length in runs]).astype(np.int64, copy=False)
        sizes = {length for *_, length in runs}
        if len(sizes) == 1:
            views = [_strided(u8, pos + 9 + _MSG_HEADER, count, 9 + length, length - _MSG_HEADER)
                     for pos, count, length in runs]
            # One run (a chunk of one topic): a view into the chunk, not a copy.
            yield ChannelPayloads(log_time, views[0] if len(views) == 1 else np.concatenate(views),
                                  None)
        else:
            yield ChannelPayloads(log_time, None, [
                row.tobytes() for pos, count, length in runs
                for row in _strided(u8, pos + 9 + _MSG_HEADER, count, 9 + length,
                                    length - _MSG_HEADER)])
