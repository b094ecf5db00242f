"""
``read_imu_bag`` over bags of every kind a recorder or a tool writes, against what was written.

Bags are written by rosbags (what ``csv2bag`` writes; MCAP and SQLite3 storage, compressed per
message, per file and per chunk) and by the ``mcap`` package (small chunks, lz4 and zstd, other
topics interleaved, log times out of order and tied, several frame ids, big-endian payloads,
no chunk index, no message definitions). The arrays read must equal the values of the message
objects that were serialised, in log-time order; the covariances are the first message's.
"""

from __future__ import annotations

from pathlib import Path

from imu_planar_odom.io.bag_reader import ImuBag, read_imu_bag
from imu_planar_odom.io.bag_writer import write_odometry_bag
from imu_planar_odom.io.errors import BagError
from mcap.writer import CompressionType, Writer as McapWriter
import numpy as np
import pytest
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
IMU = 'sensor_msgs/msg/Imu'
T0_NS = 1_719_687_296_123_456_789

#: One written message: topic, type, log time (ns), the message object, little endian.
Record = tuple[str, str, int, object, bool]


def imu(k: int, frame: str, rng: np.random.Generator) -> object:
    """Return an Imu message with random readings and covariances that grow with ``k``."""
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


def serialise(msg: object, typ: str = IMU, little: bool = True) -> bytes:
    """Return the CDR payload of ``msg``."""
    return bytes(TS.serialize_cdr(msg, typ, little_endian=little))


def assert_reads_as_written(got: ImuBag, records: list[Record], topic: str) -> None:
    """Assert ``got`` holds the Imu messages of ``topic`` in ``records``, by log time."""
    mine = sorted((r for r in records if r[0] == topic), key=lambda r: r[2])  # stable
    msgs = [r[3] for r in mine]
    assert got.topic == topic and len(got.recording) == len(msgs)
    assert got.log_time_ns.tolist() == [r[2] for r in mine]
    assert got.recording.stamp_ns.tolist() == [
        m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs]
    for name, field in (('accel', 'linear_acceleration'), ('gyro', 'angular_velocity')):
        want = [[getattr(m, field).x, getattr(m, field).y, getattr(m, field).z] for m in msgs]
        assert got.recording.__getattribute__(name).tolist() == want, name
    assert got.frame_id == msgs[0].header.frame_id
    first = msgs[0]
    for name, field in (('accel', 'linear_acceleration_covariance'),
                        ('gyro', 'angular_velocity_covariance'),
                        ('orientation', 'orientation_covariance')):
        assert getattr(got.covariances, name).ravel().tolist() == list(getattr(first, field))
    frames = sorted({m.header.frame_id for m in msgs})
    assert any('several frame_ids' in n for n in got.recording.notes) == (len(frames) > 1)


def rosbags_bag(out: Path, records: list[Record], compression: str | None = None,
                storage: StoragePlugin = StoragePlugin.MCAP) -> Path:
    """Write ``records`` with rosbags' writer into the rosbag2 directory ``out``."""
    w = Writer(out, version=9, storage_plugin=storage)
    if compression:
        w.set_compression(CompressionMode[compression], CompressionFormat.ZSTD)
    with w:
        conns = {}
        for topic, typ, t, msg, little in records:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
            w.write(conns[topic], t, serialise(msg, typ, little))
    return out


def mcap_file(path: Path, records: list[Record], chunk_size: int,
              compression: CompressionType, chunked: bool = True) -> Path:
    """Write ``records`` with the mcap package into the file ``path``."""
    with open(path, 'wb') as f:
        w = McapWriter(f, chunk_size=chunk_size, compression=compression,
                       use_chunking=chunked)
        w.start(profile='ros2', library='test')
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for topic, typ, t, msg, little in records:
            if typ not in schemas:
                schemas[typ] = w.register_schema(typ, 'ros2msg',
                                                 TS.generate_msgdef(typ)[0].encode())
            if topic not in channels:
                channels[topic] = w.register_channel(topic, 'cdr', schemas[typ])
            w.add_message(channels[topic], log_time=t, data=serialise(msg, typ, little),
                          publish_time=t)
        w.finish()
    return path


def plain(n: int, seed: int, frame: str = 'imu_link') -> list[Record]:
    """Return ``n`` Imu messages on ``/imu`` at 100 Hz, one frame, little endian."""
    rng = np.random.default_rng(seed)
    return [('/imu', IMU, 1_700_000_000_000_000_000 + k * 10_000_000, imu(k, frame, rng), True)
            for k in range(n)]


def test_a_csv2bag_like_bag_of_many_chunks(tmp_path: Path) -> None:
    """A rosbag2 directory of rosbags' writer, and its bare ``.mcap`` file."""
    records = plain(7000, 1)  # about 2.5 MB: three rosbags chunks of 1 MiB
    bag = rosbags_bag(tmp_path / 'bag', records)
    assert_reads_as_written(read_imu_bag(bag), records, '/imu')
    (mcap,) = bag.glob('*.mcap')
    assert_reads_as_written(read_imu_bag(mcap), records, '/imu')


@pytest.mark.parametrize('compression', [CompressionType.NONE, CompressionType.LZ4,
                                         CompressionType.ZSTD])
def test_interleaved_topics_odd_frames_and_times(tmp_path: Path,
                                                 compression: CompressionType) -> None:
    rng = np.random.default_rng(2)
    records: list[Record] = []
    for k in range(900):
        t = 1_700_000_000_000_000_000 + k * 5_000_000
        if k % 97 == 5:
            t -= 40_000_000  # recorded late: out of log-time order
        if k % 211 == 3:
            t = records[-1][2] if records else t  # the same log time as the one before
        frame = 'imu_link' if k % 50 != 7 else ('phone/imu' if k % 2 else '')
        records.append(('/imu', IMU, t, imu(k, frame, rng), k % 13 != 4))
        if k % 3 == 0:
            records.append(('/chatter', 'std_msgs/msg/String', t,
                            T['std_msgs/msg/String'](data='x' * (k % 17)), True))
        if k % 5 == 0:
            records.append(('/imu2', IMU, t + 1, imu(k, 'imu2', rng), True))
    path = mcap_file(tmp_path / 'odd.mcap', records, chunk_size=4096, compression=compression)
    got = read_imu_bag(path, topic='/imu')
    assert_reads_as_written(got, records, '/imu')
    assert any('several frame_ids' in n for n in got.recording.notes)
    assert_reads_as_written(read_imu_bag(path, topic='/imu2'), records, '/imu2')


def test_first_message_in_a_later_chunk_gives_the_covariances(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    records = [('/imu', IMU, 2_000_000_000 + k, imu(k, 'imu', rng), True) for k in range(60)]
    records.append(('/imu', IMU, 1_000, imu(999, 'imu_x', rng), True))  # earliest, written last
    got = read_imu_bag(mcap_file(tmp_path / 'late.mcap', records, chunk_size=2048,
                                 compression=CompressionType.NONE))
    assert_reads_as_written(got, records, '/imu')
    assert got.covariances.accel[0, 0] > 999 and got.frame_id == 'imu_x'


@pytest.mark.parametrize('compression', ['MESSAGE', 'FILE', 'STORAGE'])
def test_compressed_bags(tmp_path: Path, compression: str) -> None:
    records = plain(200, 4)
    got = read_imu_bag(rosbags_bag(tmp_path / 'z', records, compression))
    assert_reads_as_written(got, records, '/imu')


def test_an_mcap_without_chunks(tmp_path: Path) -> None:
    records = plain(200, 5)
    got = read_imu_bag(mcap_file(tmp_path / 'flat.mcap', records, chunk_size=4096,
                                 compression=CompressionType.NONE, chunked=False))
    assert_reads_as_written(got, records, '/imu')


def test_sqlite3_storage(tmp_path: Path) -> None:
    """A SQLite3 bag, as a directory and as its bare ``.db3`` file."""
    records = plain(300, 6)
    records[100:110] = [(*r[:3], imu(k, 'other_frame', np.random.default_rng(k)), False)
                        for k, r in enumerate(records[100:110], start=100)]
    bag = rosbags_bag(tmp_path / 'lite', records, storage=StoragePlugin.SQLITE3)
    assert_reads_as_written(read_imu_bag(bag), records, '/imu')
    (db3,) = bag.glob('*.db3')
    assert_reads_as_written(read_imu_bag(db3), records, '/imu')


def test_more_messages_than_one_decoded_chunk(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks of 7 messages: frames change and the first message of a chunk is odd."""
    from imu_planar_odom.io import bag_reader
    monkeypatch.setattr(bag_reader, 'DECODE_CHUNK', 7)
    records = plain(50, 7)
    rng = np.random.default_rng(8)
    for k in (0, 7, 15, 49):
        records[k] = (*records[k][:3], imu(k, 'x' * k, rng), k % 2 == 0)
    got = read_imu_bag(rosbags_bag(tmp_path / 'bag', records))
    assert_reads_as_written(got, records, '/imu')


@pytest.mark.parametrize('compression', [CompressionType.NONE, CompressionType.ZSTD])
def test_a_damaged_chunk_is_a_bag_error(tmp_path: Path, compression: CompressionType) -> None:
    """A record length inside a chunk, or bytes of its zstd frame, overwritten."""
    records = plain(30, 9)
    path = mcap_file(tmp_path / 'bad.mcap', records, chunk_size=1 << 20,
                     compression=compression)
    raw = bytearray(path.read_bytes())
    if compression == CompressionType.NONE:
        at = raw.index(serialise(records[0][3])[:40]) - 22 - 8  # the first message's length
        raw[at:at + 8] = (1 << 40).to_bytes(8, 'little')
    else:
        at = raw.index(b'\x28\xb5\x2f\xfd') + 40  # inside the chunk's zstd frame
        raw[at:at + 8] = bytes(8)
    path.write_bytes(bytes(raw))
    with pytest.raises(BagError, match='bad.mcap: cannot read topic /imu'):
        read_imu_bag(path)


def test_a_bag_without_message_definitions_reads_with_the_jazzy_types(tmp_path: Path) -> None:
    """No schema text in the file: the Jazzy typestore is taken, on that bag only."""
    records = plain(20, 10, 'imu')
    path = tmp_path / 'bare.mcap'
    with open(path, 'wb') as f:
        w = McapWriter(f, compression=CompressionType.NONE)
        w.start(profile='ros2', library='test')
        schema = w.register_schema(IMU, '', b'')
        channel = w.register_channel('/imu', 'cdr', schema)
        for _, _, t, msg, _ in records:
            w.add_message(channel, log_time=t, data=serialise(msg), publish_time=t)
        w.finish()
    assert_reads_as_written(read_imu_bag(path), records, '/imu')


def two_imu_topics(out: Path) -> None:
    """Write a bag with two Imu topics and one String topic using rosbags directly."""
    header, time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    vec, quat = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {t: writer.add_connection(t, IMU, typestore=TS) for t in ('/a/imu', '/b/imu')}
        text = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=TS)
        for k, (topic, conn) in enumerate(conns.items()):
            for i in range(3):
                stamp = T0_NS + i * 10_000_000 + k
                msg = T[IMU](header=header(stamp=time(sec=stamp // 10**9,
                                                      nanosec=stamp % 10**9), frame_id=topic),
                             orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
                             orientation_covariance=np.zeros(9),
                             angular_velocity=vec(x=float(k), y=0.0, z=0.0),
                             angular_velocity_covariance=np.zeros(9),
                             linear_acceleration=vec(x=0.0, y=0.0, z=9.81 + i),
                             linear_acceleration_covariance=np.zeros(9))
                writer.write(conn, stamp, serialise(msg))
        writer.write(text, T0_NS, serialise(T['std_msgs/msg/String'](data='hi'),
                                            'std_msgs/msg/String'))


def test_reader_several_imu_topics(tmp_path: Path) -> None:
    """Several Imu topics: an error naming them, unless one is picked."""
    out = tmp_path / 'bag'
    two_imu_topics(out)
    with pytest.raises(BagError, match='several sensor_msgs/msg/Imu topics') as info:
        read_imu_bag(out)
    assert '/a/imu' in str(info.value) and '/b/imu' in str(info.value)
    bag = read_imu_bag(out, topic='/b/imu')
    assert bag.topic == '/b/imu' and bag.frame_id == '/b/imu'
    assert bag.recording.gyro[:, 0].tolist() == [1.0, 1.0, 1.0]
    assert bag.recording.accel[:, 2].tolist() == [9.81, 10.81, 11.81]
    with pytest.raises(BagError, match='std_msgs/msg/String, not sensor_msgs/msg/Imu'):
        read_imu_bag(out, topic='/chatter')
    with pytest.raises(BagError) as info:
        read_imu_bag(out, topic='/nope')
    assert str(info.value).endswith(
        'no topic /nope; topics present: /a/imu (sensor_msgs/msg/Imu), /b/imu '
        '(sensor_msgs/msg/Imu), /chatter (std_msgs/msg/String)')


def test_reader_empty_imu_topic(tmp_path: Path) -> None:
    """An Imu topic without messages is an error, not an empty recording."""
    out = tmp_path / 'bag'
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/imu', IMU, typestore=TS)
    with pytest.raises(BagError, match='topic /imu has no messages'):
        read_imu_bag(out)


def test_reader_no_imu_topic(tmp_path: Path) -> None:
    """A bag without Imu topics: the error lists what is there."""
    out = tmp_path / 'odom'
    zeros = np.zeros(5)
    write_odometry_bag(out, T0_NS + np.arange(5, dtype=np.int64) * 10_000_000, zeros, zeros,
                       zeros, zeros, zeros)
    with pytest.raises(BagError, match='no sensor_msgs/msg/Imu topic') as info:
        read_imu_bag(out)
    assert '/odom (nav_msgs/msg/Odometry)' in str(info.value)
    assert '/path (nav_msgs/msg/Path)' in str(info.value)


def test_reader_not_a_bag(tmp_path: Path) -> None:
    """Missing paths, plain folders, other files and corrupt MCAP give a BagError."""
    with pytest.raises(BagError, match='no such file or directory'):
        read_imu_bag(tmp_path / 'missing')
    folder = tmp_path / 'folder'
    folder.mkdir()
    with pytest.raises(BagError, match='not a rosbag2 directory'):
        read_imu_bag(folder)
    text = tmp_path / 'notes.csv'
    text.write_text('t,x\n1,2\n')
    with pytest.raises(BagError, match='not a rosbag2 bag'):
        read_imu_bag(text)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='cannot open'):
        read_imu_bag(junk)
