"""Round trips and failure modes of the rosbag2 MCAP bag writer (read back by the reader)."""

from __future__ import annotations

import math
import os
from pathlib import Path
import signal
import tempfile
import threading

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from imu_planar_odom.io.bag_reader import read_imu_bag
from imu_planar_odom.io.bag_writer import OFFERED_QOS, write_imu_bag, write_odometry_bag
from imu_planar_odom.io.errors import OptionError, OutputError, TerminatedError
from imu_planar_odom.io.noise import estimate_rest_covariance
from imu_planar_odom.io.recording import ImuRecording
from imu_planar_odom.io.signals_and_staging import atomic_output_dir
from mcap.reader import make_reader
from mcap_decode import read_ros2_messages
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
import yaml


T0_NS = 1_719_687_296_123_456_789
JAZZY = get_typestore(Stores.ROS2_JAZZY)
INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def make_recording(n: int = 300, rate_hz: float = 100.0, seed: int = 0) -> ImuRecording:
    """Return a face-up recording with noise and a little motion, jittered stamps."""
    rng = np.random.default_rng(seed)
    dt_ns = int(1e9 / rate_hz)
    stamps = T0_NS + np.arange(n, dtype=np.int64) * dt_ns + rng.integers(0, 1000, n)
    accel = rng.normal(0.0, 0.02, (n, 3)) + np.array([0.0, 0.0, 9.81])
    accel[n // 2:, 1] += np.sin(np.arange(n - n // 2) * 0.1)
    gyro = rng.normal(0.0, 0.002, (n, 3))
    return ImuRecording(stamp_ns=stamps.astype(np.int64), accel=accel, gyro=gyro,
                        source_format='generic', time_base='synthetic', sources=('x.csv',))


def mcap_file(bag: Path) -> Path:
    """Return the only .mcap file of a rosbag2 directory."""
    files = sorted(bag.glob('*.mcap'))
    assert len(files) == 1, files
    return files[0]


def load_metadata(bag: Path) -> dict:
    """Return the parsed rosbag2_bagfile_information of metadata.yaml."""
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def stamp_of(header: object) -> int:
    """Return a decoded header's stamp in ns."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


ACCEL_COV = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.002], [0.0, 0.002, 0.03]])
GYRO_COV = np.diag([1e-5, 2e-5, 3e-5])


def test_imu_round_trip_mcap_ros2(tmp_path: Path) -> None:
    """Every field read back by mcap_ros2 equals what was written, exactly."""
    rec = make_recording()
    out = tmp_path / 'bag'
    summary = write_imu_bag(out, rec, topic='/phone/imu', frame_id='phone_imu',
                            accel_cov=ACCEL_COV, gyro_cov=GYRO_COV)
    assert summary.path == out
    assert summary.topics == ('/phone/imu',)
    assert summary.message_count == len(rec)
    assert summary.first_stamp_ns == int(rec.stamp_ns[0])
    assert summary.last_stamp_ns == int(rec.stamp_ns[-1])

    msgs = list(read_ros2_messages(str(mcap_file(out))))
    assert len(msgs) == len(rec)
    for i, m in enumerate(msgs):
        assert m.channel.topic == '/phone/imu'
        assert m.schema.name == 'sensor_msgs/msg/Imu'
        msg = m.ros_msg
        assert stamp_of(msg.header) == rec.stamp_ns[i]
        assert m.log_time_ns == rec.stamp_ns[i]
        assert msg.header.frame_id == 'phone_imu'
        acc, gyr = msg.linear_acceleration, msg.angular_velocity
        assert (acc.x, acc.y, acc.z) == tuple(rec.accel[i])
        assert (gyr.x, gyr.y, gyr.z) == tuple(rec.gyro[i])
        q = msg.orientation
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 0.0)
        assert list(msg.orientation_covariance) == [-1.0] + [0.0] * 8
        assert list(msg.linear_acceleration_covariance) == ACCEL_COV.reshape(9).tolist()
        assert list(msg.angular_velocity_covariance) == GYRO_COV.reshape(9).tolist()


def test_imu_round_trip_read_imu_bag(tmp_path: Path) -> None:
    """read_imu_bag returns the recording, log times, frame, topic and covariances."""
    rec = make_recording(seed=3)
    out = tmp_path / 'bag'
    write_imu_bag(out, rec, frame_id='imu_link', accel_cov=ACCEL_COV, gyro_cov=GYRO_COV)
    bag = read_imu_bag(out)
    np.testing.assert_array_equal(bag.recording.stamp_ns, rec.stamp_ns)
    np.testing.assert_array_equal(bag.recording.accel, rec.accel)
    np.testing.assert_array_equal(bag.recording.gyro, rec.gyro)
    np.testing.assert_array_equal(bag.log_time_ns, rec.stamp_ns)
    assert bag.log_time_ns.dtype == np.int64
    assert bag.recording.source_format == 'bag'
    assert bag.recording.sources == (str(out),)
    assert bag.frame_id == 'imu_link'
    assert bag.topic == '/imu'
    np.testing.assert_array_equal(bag.covariances.accel, ACCEL_COV)
    np.testing.assert_array_equal(bag.covariances.gyro, GYRO_COV)
    assert bag.covariances.orientation[0, 0] == -1.0
    with Reader(out) as reader:
        assert [(c.topic, c.msgtype) for c in reader.connections] == [
            ('/imu', 'sensor_msgs/msg/Imu')]


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(deadline=None, max_examples=25, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), n=st.integers(min_value=1, max_value=40))
def test_round_trip_property(data: st.DataObject, n: int) -> None:
    """Any finite values and int stamps survive write and read bit for bit."""
    steps = data.draw(st.lists(st.integers(1, 10**10), min_size=n, max_size=n))
    start = data.draw(st.integers(0, 2**31 * 10**9 - 10**12))
    stamps = np.asarray(start + np.cumsum(steps) - steps[0], dtype=np.int64)
    values = data.draw(st.lists(finite, min_size=6 * n, max_size=6 * n))
    arr = np.asarray(values, dtype=np.float64).reshape(n, 6)
    rec = ImuRecording(stamp_ns=stamps, accel=arr[:, :3].copy(), gyro=arr[:, 3:].copy(),
                       source_format='generic')
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'bag'
        write_imu_bag(out, rec, accel_cov=np.eye(3), gyro_cov=np.eye(3))
        bag = read_imu_bag(out)
    np.testing.assert_array_equal(bag.recording.stamp_ns, rec.stamp_ns)
    assert bag.recording.accel.tobytes() == rec.accel.tobytes()
    assert bag.recording.gyro.tobytes() == rec.gyro.tobytes()


def test_metadata_yaml_matches_rosbag2_jazzy(tmp_path: Path) -> None:
    """metadata.yaml is version 9, mcap, uncompressed, one explicit offered QoS profile."""
    rec = make_recording(n=50)
    out = tmp_path / 'bag'
    write_imu_bag(out, rec)
    meta = load_metadata(out)
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['compression_format'] == ''
    assert meta['compression_mode'] == ''
    assert meta['message_count'] == 50
    assert meta['starting_time']['nanoseconds_since_epoch'] == int(rec.stamp_ns[0])
    assert meta['duration']['nanoseconds'] == int(rec.stamp_ns[-1] - rec.stamp_ns[0])
    assert meta['relative_file_paths'] == [mcap_file(out).name]
    (topic,) = meta['topics_with_message_count']
    assert topic['message_count'] == 50
    tm = topic['topic_metadata']
    assert tm['name'] == '/imu'
    assert tm['type'] == 'sensor_msgs/msg/Imu'
    assert tm['serialization_format'] == 'cdr'
    assert tm['type_description_hash'] == JAZZY.hash_rihs01('sensor_msgs/msg/Imu')
    profiles = tm['offered_qos_profiles']
    assert isinstance(profiles, list) and len(profiles) == 1
    (qos,) = profiles
    assert qos['reliability'] == 'reliable'
    assert qos['durability'] == 'volatile'
    assert qos['history'] == 'keep_last'
    assert qos['depth'] == 10
    assert qos['liveliness'] == 'automatic'
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        assert qos[key] == INFINITE
    assert qos['avoid_ros_namespace_conventions'] is False
    # rosbags' own parser (rosbags.rosbag2.metadata.parse_qos) reads it back as written.
    with Reader(out) as reader:
        (conn,) = reader.connections
        assert conn.ext.offered_qos_profiles == [OFFERED_QOS]


def test_mcap_summary_has_statistics_and_indexes(tmp_path: Path) -> None:
    """The MCAP summary holds Statistics, chunk and message indexes; chunks are uncompressed."""
    rec = make_recording(n=4000)   # ~1.4 MB of messages: more than one 1 MiB chunk
    out = tmp_path / 'bag'
    write_imu_bag(out, rec)
    with mcap_file(out).open('rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        assert summary is not None
        stats = summary.statistics
        assert stats is not None
        assert stats.message_count == 4000
        assert stats.message_start_time == int(rec.stamp_ns[0])
        assert stats.message_end_time == int(rec.stamp_ns[-1])
        (channel_id, channel), = summary.channels.items()
        assert stats.channel_message_counts == {channel_id: 4000}
        assert len(summary.chunk_indexes) >= 2
        assert stats.chunk_count == len(summary.chunk_indexes)
        for index in summary.chunk_indexes:
            assert index.compression == ''
            assert index.compressed_size == index.uncompressed_size
            assert index.message_index_length > 0
            assert channel_id in index.message_index_offsets
        assert [m.name for m in summary.metadata_indexes] == ['rosbag2']
        assert header.profile == 'ros2'
        (schema,) = summary.schemas.values()
        assert schema.name == 'sensor_msgs/msg/Imu'
        assert schema.encoding == 'ros2msg'
        assert channel.message_encoding == 'cdr'
        channel_qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert channel_qos == load_metadata(out)['topics_with_message_count'][0][
            'topic_metadata']['offered_qos_profiles']
        # The message indexes are usable: an indexed time-range read returns the right slice.
        lo, hi = int(rec.stamp_ns[1000]), int(rec.stamp_ns[3000])
        got = [m.log_time for _, _, m in reader.iter_messages(starting_at=lo, ending_before=hi)]
    assert got == rec.stamp_ns[1000:3000].tolist()


def test_estimated_covariance_is_written_when_missing(tmp_path: Path) -> None:
    """Without covariances the writer uses the recording's own rest noise."""
    rec = make_recording(n=600, seed=7)
    out = tmp_path / 'bag'
    write_imu_bag(out, rec)
    accel_cov, gyro_cov = estimate_rest_covariance(rec.stamp_ns, rec.accel, rec.gyro)
    bag = read_imu_bag(out)
    np.testing.assert_array_equal(bag.covariances.accel, accel_cov)
    np.testing.assert_array_equal(bag.covariances.gyro, gyro_cov)
    assert (np.diag(bag.covariances.accel) > 0).all()


def test_rest_covariance_finds_the_still_window() -> None:
    """The stillest window is found and its variances approximate the true noise."""
    rng = np.random.default_rng(11)
    n, rate = 3000, 100.0
    stamps = T0_NS + (np.arange(n) * 1e9 / rate).astype(np.int64)
    sigma_a, sigma_g = 0.01, 0.001
    accel = rng.normal(0, 0.3, (n, 3)) + [0.0, 0.0, 9.81]
    gyro = rng.normal(0, 0.2, (n, 3))
    still = slice(1200, 1700)
    accel[still] = rng.normal(0, sigma_a, (500, 3)) + [0.0, 0.0, 9.81]
    gyro[still] = rng.normal(0, sigma_g, (500, 3))
    accel_cov, gyro_cov = estimate_rest_covariance(stamps, accel, gyro, window_s=1.0)
    assert accel_cov.shape == gyro_cov.shape == (3, 3)
    assert (accel_cov == np.diag(np.diag(accel_cov))).all()
    # Within a factor 2 of the true variance (the moving parts are ~900x and ~40000x larger).
    assert np.all(np.diag(accel_cov) > sigma_a**2 / 2) and np.all(np.diag(accel_cov) <
                                                                  sigma_a**2 * 2)
    assert np.all(np.diag(gyro_cov) > sigma_g**2 / 2) and np.all(np.diag(gyro_cov) <
                                                                 sigma_g**2 * 2)


@settings(deadline=None, max_examples=40)
@given(data=st.data(), n=st.integers(2, 60), w=st.integers(2, 20))
def test_rest_covariance_matches_brute_force(data: st.DataObject, n: int, w: int) -> None:
    """The vectorised search picks the same window as a loop over all windows."""
    seed = data.draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    stamps = np.arange(n, dtype=np.int64) * 10_000_000
    accel = rng.normal(0, 1, (n, 3)) * rng.uniform(0.01, 10, 3) + [0, 0, 9.81]
    gyro = rng.normal(0, 1, (n, 3)) * rng.uniform(0.001, 1, 3)
    window_s = w * 0.01
    accel_cov, gyro_cov = estimate_rest_covariance(stamps, accel, gyro, window_s=window_s)
    x = np.hstack([accel, gyro])
    ww = min(n, w)
    total = x.var(axis=0, ddof=1)
    scores = [(x[i:i + ww].var(axis=0, ddof=1) / total).sum() for i in range(n - ww + 1)]
    order = np.argsort(scores)
    if len(scores) > 1 and scores[order[1]] - scores[order[0]] <= 1e-9 * scores[order[0]]:
        return   # a near tie: either window is right
    best = x[order[0]:order[0] + ww].var(axis=0, ddof=1)
    np.testing.assert_allclose(np.diag(accel_cov), best[:3], rtol=1e-9)
    np.testing.assert_allclose(np.diag(gyro_cov), best[3:], rtol=1e-9)


def odometry_arrays(n: int = 200, dt_ns: int = 10_000_000) -> dict[str, np.ndarray]:
    """Return a planar trajectory: a circle at 1 m/s, 0.5 rad/s."""
    t = np.arange(n) * dt_ns * 1e-9
    yaw = np.unwrap(0.5 * t + 0.1)
    return {
        'stamp_ns': T0_NS + np.arange(n, dtype=np.int64) * dt_ns,
        'x': 2.0 * np.sin(0.5 * t), 'y': 2.0 * (1 - np.cos(0.5 * t)), 'yaw': yaw,
        'v': np.full(n, 1.0), 'yaw_rate': np.full(n, 0.5),
    }


def test_odometry_round_trip(tmp_path: Path) -> None:
    """Odometry pose, yaw quaternion, twist, covariance and the growing path read back."""
    arr = odometry_arrays()
    n = arr['stamp_ns'].shape[0]
    cov = np.tile(np.arange(1.0, 7.0), (n, 1)) * 1e-3
    out = tmp_path / 'odom'
    summary = write_odometry_bag(out, **arr, pose_cov_diag=cov, path_period_s=0.2)
    # 200 samples 10 ms apart, one path per 0.2 s grid step: samples 0, 20, ..., 180.
    assert summary.topics == ('/odom', '/path')
    assert summary.message_counts == (n, 10)
    msgs = list(read_ros2_messages(str(mcap_file(out))))
    odom = [m for m in msgs if m.channel.topic == '/odom']
    paths = [m for m in msgs if m.channel.topic == '/path']
    assert len(odom) == n and len(paths) == 10
    for i, m in enumerate(odom):
        msg = m.ros_msg
        assert stamp_of(msg.header) == arr['stamp_ns'][i] == m.log_time_ns
        assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        assert (p.x, p.y, p.z) == (arr['x'][i], arr['y'][i], 0.0)
        assert (q.x, q.y) == (0.0, 0.0)
        assert q.z ** 2 + q.w ** 2 == pytest.approx(1.0, abs=1e-15)
        assert math.atan2(2 * q.w * q.z, 1 - 2 * q.z ** 2) == pytest.approx(
            math.remainder(arr['yaw'][i], 2 * math.pi), abs=1e-12)
        tw = msg.twist.twist
        assert (tw.linear.x, tw.linear.y, tw.linear.z) == (arr['v'][i], 0.0, 0.0)
        assert (tw.angular.x, tw.angular.y, tw.angular.z) == (0.0, 0.0, arr['yaw_rate'][i])
        c = np.asarray(msg.pose.covariance).reshape(6, 6)
        np.testing.assert_array_equal(c, np.diag(cov[i]))
    sizes = [len(m.ros_msg.poses) for m in paths]
    assert sizes == list(range(1, 11))
    path_stamps = [stamp_of(m.ros_msg.header) for m in paths]
    assert path_stamps == arr['stamp_ns'][::20].tolist()
    assert all(b > a for a, b in zip(path_stamps, path_stamps[1:]))
    for m in paths:
        assert m.ros_msg.header.frame_id == 'odom'
        last = m.ros_msg.poses[-1]
        j = int(np.searchsorted(arr['stamp_ns'], stamp_of(last.header)))
        assert (last.pose.position.x, last.pose.position.y) == (arr['x'][j], arr['y'][j])


def test_odometry_path_min_distance(tmp_path: Path) -> None:
    """Kept path poses are at least path_min_distance_m apart; the path ends at the odometry."""
    arr = odometry_arrays(n=300)
    out = tmp_path / 'odom'
    write_odometry_bag(out, **arr, path_period_s=0.05, path_min_distance_m=0.3)
    paths = [m.ros_msg for m in read_ros2_messages(str(mcap_file(out)), topics=['/path'])]
    assert len(paths) == 60
    final = paths[-1].poses
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in final])
    steps = np.hypot(*np.diff(xy[:-1], axis=0).T)
    assert (steps >= 0.3).all()
    assert len(final) < 60
    for msg in paths:
        end = msg.poses[-1]
        assert stamp_of(end.header) == stamp_of(msg.header)


def test_odometry_rejects_bad_arguments(tmp_path: Path) -> None:
    """Mismatched shapes, bad periods and topics raise before anything is written."""
    arr = odometry_arrays(n=10)
    with pytest.raises(OutputError, match='x: need shape'):
        write_odometry_bag(tmp_path / 'a', **{**arr, 'x': np.zeros(9)})
    with pytest.raises(OptionError, match='path_period_s'):
        write_odometry_bag(tmp_path / 'b', **arr, path_period_s=0.0)
    with pytest.raises(OptionError, match='topic'):
        write_odometry_bag(tmp_path / 'c', **arr, odom_topic='odom')
    assert list(tmp_path.iterdir()) == []


def test_exception_mid_write_leaves_nothing(tmp_path: Path) -> None:
    """An exception from inside the write removes the staging directory; no OUT appears."""
    rec = make_recording(n=1000)
    out = tmp_path / 'bag'
    seen: list[int] = []

    def boom(done: int, total: int) -> None:
        seen.append(done)
        if done >= total // 2:
            raise RuntimeError('disk on fire')

    with pytest.raises(RuntimeError, match='disk on fire'):
        write_imu_bag(out, rec, progress=boom)
    assert seen and seen[-1] < 1000
    assert list(tmp_path.iterdir()) == []


def test_existing_output_refused_then_replaced_with_force(tmp_path: Path) -> None:
    """An existing OUT is refused and left alone; with force it is replaced whole."""
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'precious.txt').write_text('keep me')
    rec = make_recording(n=20)
    with pytest.raises(OutputError, match='already exists'):
        write_imu_bag(out, rec)
    assert (out / 'precious.txt').read_text() == 'keep me'

    write_imu_bag(out, rec, force=True)
    assert not (out / 'precious.txt').exists()
    assert read_imu_bag(out).recording.stamp_ns.tolist() == rec.stamp_ns.tolist()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag']


def test_failed_forced_write_keeps_the_old_output(tmp_path: Path) -> None:
    """With force, a write that fails leaves the previous OUT untouched."""
    out = tmp_path / 'bag'
    old = make_recording(n=20, seed=1)
    write_imu_bag(out, old)

    def boom(done: int, total: int) -> None:
        raise RuntimeError('stop')

    with pytest.raises(RuntimeError):
        write_imu_bag(out, make_recording(n=500, seed=2), force=True, progress=boom)
    np.testing.assert_array_equal(read_imu_bag(out).recording.accel, old.accel)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag']


@pytest.mark.usefixtures('sigint_not_ignored')
@pytest.mark.parametrize('sig, exc', [(signal.SIGTERM, TerminatedError),
                                      (signal.SIGINT, KeyboardInterrupt)])
def test_signal_mid_write_leaves_nothing(tmp_path: Path, sig: int,
                                         exc: type[BaseException]) -> None:
    """SIGTERM or SIGINT during the write removes everything and restores the handlers."""
    before = signal.getsignal(sig)
    rec = make_recording(n=1000)
    out = tmp_path / 'bag'
    sent: list[int] = []

    def kill(done: int, total: int) -> None:
        if not sent and done >= total // 3:
            sent.append(done)
            os.kill(os.getpid(), sig)

    with pytest.raises(exc) as info:
        write_imu_bag(out, rec, progress=kill)
    if exc is TerminatedError:
        assert info.value.signum == signal.SIGTERM
    assert sent
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(sig) == before


def test_atomic_output_dir_stages_beside_out(tmp_path: Path) -> None:
    """The staging directory is hidden beside OUT and named like OUT; success renames it."""
    out = tmp_path / 'result'
    with atomic_output_dir(out, force=False) as staged:
        assert staged.is_dir() and staged.name == 'result'
        assert staged.parent.parent == tmp_path
        assert staged.parent.name.startswith(f'.result.partial-{os.getpid()}')
        (staged / 'a.txt').write_text('a')
        assert not out.exists()
    assert (out / 'a.txt').read_text() == 'a'
    assert [p.name for p in tmp_path.iterdir()] == ['result']


def test_atomic_output_dir_in_a_thread(tmp_path: Path) -> None:
    """Outside the main thread no handlers are installed and the rename still happens."""
    errors: list[BaseException] = []

    def work() -> None:
        try:
            with atomic_output_dir(tmp_path / 'out') as staged:
                (staged / 'f').write_text('x')
        except BaseException as err:   # noqa: B036 - reported to the main thread
            errors.append(err)

    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    assert errors == []
    assert (tmp_path / 'out' / 'f').read_text() == 'x'


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    """Non-finite samples, bad names and covariances raise; nothing is written."""
    rec = make_recording(n=10)
    accel = rec.accel.copy()
    accel[4, 1] = np.nan
    bad = ImuRecording(rec.stamp_ns, accel, rec.gyro, 'generic')
    with pytest.raises(OutputError, match=r'accel: sample 4 .* not finite'):
        write_imu_bag(tmp_path / 'a', bad)
    with pytest.raises(OptionError, match='topic'):
        write_imu_bag(tmp_path / 'b', rec, topic='imu')
    with pytest.raises(OptionError, match='frame'):
        write_imu_bag(tmp_path / 'c', rec, frame_id='/imu_link')
    with pytest.raises(OptionError, match='accel_cov'):
        write_imu_bag(tmp_path / 'd', rec, accel_cov=-np.eye(3))
    empty = ImuRecording(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), 'generic')
    with pytest.raises(OutputError, match='nothing to write'):
        write_imu_bag(tmp_path / 'e', empty)
    assert list(tmp_path.iterdir()) == []


def test_odometry_bag_path_is_capped(tmp_path: Path) -> None:
    """No Path message holds more than path_max_poses, and the last ends at the last pose."""
    n = 3000
    stamp = T0_NS + np.arange(n, dtype=np.int64) * 10_000_000
    ang = np.linspace(0.0, 20.0 * math.pi, n)
    x, y = np.cos(ang), np.sin(ang)
    out = tmp_path / 'capped'
    write_odometry_bag(out, stamp, x, y, ang, np.ones(n), np.ones(n), path_period_s=0.5,
                       path_max_poses=50)
    paths = [m.ros_msg for m in read_ros2_messages(str(mcap_file(out)), topics=['/path'])]
    assert paths and max(len(p.poses) for p in paths) <= 50
    last = paths[-1].poses
    assert len(last) >= 25 and last[0].pose.position.x == pytest.approx(1.0)
    with pytest.raises(OptionError, match='path_max_poses'):
        write_odometry_bag(tmp_path / 'bad', stamp, x, y, ang, np.ones(n), np.ones(n),
                           path_max_poses=2)
