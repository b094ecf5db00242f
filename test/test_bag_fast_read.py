"""
``read_imu_bag``'s chunk-by-chunk numpy path equals rosbags' iteration and deserialiser.

Bags are written by rosbags (what ``csv2bag`` writes) and by the ``mcap`` package (small
chunks, lz4 and zstd, other topics interleaved, log times out of order, several frame ids,
big-endian payloads, no chunk index); each is read twice, with the fast path and with it
switched off, and every array, note and covariance must be equal.
"""

from __future__ import annotations

from pathlib import Path

from imu_planar_odom.io import bag_reader
from imu_planar_odom.io.bag_reader import ImuBag, read_imu_bag
from imu_planar_odom.io.errors import BagError
from mcap.writer import CompressionType, Writer as McapWriter
import numpy as np
import pytest
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
IMU = 'sensor_msgs/msg/Imu'


def imu(k: int, frame: str, rng: np.random.Generator) -> object:
    """Return an Imu message with random readings."""
    def vec(v: np.ndarray) -> object:
        return T['geometry_msgs/msg/Vector3'](x=v[0], y=v[1], z=v[2])
    return T[IMU](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=1_700_000_000 + k // 100, nanosec=(k % 100) * 10_000_000 + 7), frame_id=frame),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=0.0),
        orientation_covariance=np.r_[-1.0, np.zeros(8)],
        angular_velocity=vec(rng.normal(0, 1, 3)),
        angular_velocity_covariance=np.diag(rng.uniform(0, 1, 3) + k).ravel(),
        linear_acceleration=vec(rng.normal(0, 9, 3)),
        linear_acceleration_covariance=np.diag(rng.uniform(0, 1, 3) + k).ravel())


def both(path: Path, monkeypatch: pytest.MonkeyPatch, topic: str | None = None
         ) -> tuple[ImuBag, ImuBag]:
    """Read ``path`` with the fast path and with rosbags only; return both."""
    calls: list[object] = []
    real = bag_reader._decode_chunks

    def spy(reader: object, name: str) -> object:
        out = real(reader, name)
        calls.append(out)
        return out
    monkeypatch.setattr(bag_reader, '_decode_chunks', spy)
    fast = read_imu_bag(path, topic)
    monkeypatch.setattr(bag_reader, '_decode_chunks', lambda reader, name: False)
    slow = read_imu_bag(path, topic)
    monkeypatch.setattr(bag_reader, '_decode_chunks', real)
    assert calls and calls[0] is not False, 'the fast path was not taken'
    return fast, slow


def assert_same(a: ImuBag, b: ImuBag) -> None:
    """Assert two reads of one bag are equal in every field."""
    for k in ('stamp_ns', 'accel', 'gyro'):
        assert np.array_equal(getattr(a.recording, k), getattr(b.recording, k)), k
    assert np.array_equal(a.log_time_ns, b.log_time_ns)
    assert a.recording.notes == b.recording.notes
    assert (a.frame_id, a.topic) == (b.frame_id, b.topic)
    for k in ('accel', 'gyro', 'orientation'):
        assert np.array_equal(getattr(a.covariances, k), getattr(b.covariances, k)), k


def rosbags_bag(tmp_path: Path, payloads: list[tuple[str, int, bytes]], name: str = 'bag',
                compression: str | None = None) -> Path:
    """Write ``(topic, log time, Imu payload)`` with rosbags' MCAP writer; return the folder."""
    out = tmp_path / name
    w = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression:
        w.set_compression(CompressionMode[compression], CompressionFormat.ZSTD)
    with w:
        conns = {}
        for topic, t, raw in payloads:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, IMU, typestore=TS)
            w.write(conns[topic], t, raw)
    return out


def mcap_file(path: Path, records: list[tuple[str, str, int, bytes]], chunk_size: int,
              compression: CompressionType, chunked: bool = True) -> Path:
    """Write ``(topic, type, log time, payload)`` with the mcap package; return the file."""
    with open(path, 'wb') as f:
        w = McapWriter(f, chunk_size=chunk_size, compression=compression,
                       use_chunking=chunked)
        w.start(profile='ros2', library='test')
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for topic, typ, t, raw in records:
            if typ not in schemas:
                schemas[typ] = w.register_schema(typ, 'ros2msg',
                                                 TS.generate_msgdef(typ)[0].encode())
            if topic not in channels:
                channels[topic] = w.register_channel(topic, 'cdr', schemas[typ])
            w.add_message(channels[topic], log_time=t, data=raw, publish_time=t)
        w.finish()
    return path


def serialise(msg: object, typ: str = IMU, little: bool = True) -> bytes:
    """Return the CDR payload of ``msg``."""
    return bytes(TS.serialize_cdr(msg, typ, little_endian=little))


def test_a_csv2bag_like_bag_of_many_chunks(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(1)
    n = 7000  # about 2.5 MB: three rosbags chunks of 1 MiB
    data = [('/imu', 1_700_000_000_000_000_000 + k * 10_000_000,
             serialise(imu(k, 'imu_link', rng))) for k in range(n)]
    fast, slow = both(rosbags_bag(tmp_path, data), monkeypatch)
    assert len(fast.recording) == n
    assert_same(fast, slow)


@pytest.mark.parametrize('compression', [CompressionType.NONE, CompressionType.LZ4,
                                         CompressionType.ZSTD])
def test_interleaved_topics_odd_frames_and_times(
        tmp_path: Path, compression: CompressionType, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(2)
    recs: list[tuple[str, str, int, bytes]] = []
    for k in range(900):
        t = 1_700_000_000_000_000_000 + k * 5_000_000
        if k % 97 == 5:
            t -= 40_000_000  # recorded late: out of log-time order
        if k % 211 == 3:
            t = recs[-1][2] if recs else t  # the same log time as the one before
        frame = 'imu_link' if k % 50 != 7 else ('phone/imu' if k % 2 else '')
        recs.append(('/imu', IMU, t, serialise(imu(k, frame, rng), little=k % 13 != 4)))
        if k % 3 == 0:
            other = T['std_msgs/msg/String'](data='x' * (k % 17))
            recs.append(('/chatter', 'std_msgs/msg/String', t,
                         serialise(other, 'std_msgs/msg/String')))
        if k % 5 == 0:
            recs.append(('/imu2', IMU, t + 1, serialise(imu(k, 'imu2', rng))))
    path = mcap_file(tmp_path / 'odd.mcap', recs, chunk_size=4096, compression=compression)
    fast, slow = both(path, monkeypatch, topic='/imu')
    assert len(fast.recording) == 900
    assert_same(fast, slow)
    assert any('several frame_ids' in n for n in fast.recording.notes)
    fast2, slow2 = both(path, monkeypatch, topic='/imu2')
    assert_same(fast2, slow2)


def test_first_message_in_a_later_chunk_gives_the_covariances(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    recs = [('/imu', IMU, 2_000_000_000 + k, serialise(imu(k, 'imu', rng))) for k in range(60)]
    recs.append(('/imu', IMU, 1_000, serialise(imu(999, 'imu_x', rng))))  # earliest, last
    path = mcap_file(tmp_path / 'late.mcap', recs, chunk_size=2048,
                     compression=CompressionType.NONE)
    fast, slow = both(path, monkeypatch)
    assert_same(fast, slow)
    assert fast.covariances.accel[0, 0] > 999 and fast.frame_id == 'imu_x'


def test_compressed_and_unindexed_bags_read_the_same(tmp_path: Path) -> None:
    """Per-message compression and an MCAP without chunk index take rosbags' path."""
    rng = np.random.default_rng(4)
    recs = [('/imu', IMU, 1_000_000_000 + k * 1_000, serialise(imu(k, 'imu', rng)))
            for k in range(200)]
    unindexed = mcap_file(tmp_path / 'flat.mcap', recs, chunk_size=4096,
                          compression=CompressionType.NONE, chunked=False)
    per_message = rosbags_bag(tmp_path, [(t, s, r) for t, _, s, r in recs], 'zmsg', 'MESSAGE')
    per_file = rosbags_bag(tmp_path, [(t, s, r) for t, _, s, r in recs], 'zfile', 'FILE')
    per_chunk = rosbags_bag(tmp_path, [(t, s, r) for t, _, s, r in recs], 'zchunk', 'STORAGE')
    reference = read_imu_bag(rosbags_bag(tmp_path, [(t, s, r) for t, _, s, r in recs], 'ref'))
    for path in (unindexed, per_message, per_file, per_chunk):
        got = read_imu_bag(path)
        assert np.array_equal(got.recording.accel, reference.recording.accel)
        assert np.array_equal(got.recording.stamp_ns, reference.recording.stamp_ns)


def test_a_chunk_that_does_not_add_up_is_a_bag_error(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    recs = [('/imu', IMU, 1_000_000_000 + k * 1_000, serialise(imu(k, 'imu', rng)))
            for k in range(30)]
    path = mcap_file(tmp_path / 'bad.mcap', recs, chunk_size=1 << 20,
                     compression=CompressionType.NONE)
    raw = bytearray(path.read_bytes())
    at = raw.index(serialise(imu(0, 'imu', np.random.default_rng(5)))[:40]) - 22 - 8
    raw[at:at + 8] = (1 << 40).to_bytes(8, 'little')  # the first message's record length
    path.write_bytes(bytes(raw))
    with pytest.raises(BagError, match='bad.mcap: cannot read topic /imu'):
        read_imu_bag(path)


def test_a_bag_without_message_definitions_reads_with_the_jazzy_types(tmp_path: Path) -> None:
    """No schema text in the file: the Jazzy typestore is taken, on that bag only."""
    rng = np.random.default_rng(6)
    path = tmp_path / 'bare.mcap'
    with open(path, 'wb') as f:
        w = McapWriter(f, compression=CompressionType.NONE)
        w.start(profile='ros2', library='test')
        schema = w.register_schema(IMU, '', b'')
        channel = w.register_channel('/imu', 'cdr', schema)
        for k in range(20):
            w.add_message(channel, log_time=1_000 + k, data=serialise(imu(k, 'imu', rng)),
                          publish_time=1_000 + k)
        w.finish()
    got = read_imu_bag(path)
    assert len(got.recording) == 20 and got.frame_id == 'imu'
