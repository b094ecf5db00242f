"""The numpy Imu encoder and the bag writer on it: byte for byte what rosbags serialises."""

from __future__ import annotations

from pathlib import Path

from imu_planar_odom.io import bag_writer
from imu_planar_odom.io.bag_writer import TYPESTORE, write_imu_bag
from imu_planar_odom.io.cdr import align
from imu_planar_odom.io.imu_cdr import decode_imu_payloads, payload_size
from imu_planar_odom.io.imu_cdr_pack import pack_imu_payloads
from imu_planar_odom.io.recording import ImuRecording, MAX_STAMP_NS
from mcap_decode import read_ros2_messages
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

T = TYPESTORE.types
IMU = 'sensor_msgs/msg/Imu'
ORIENTATION_COV = np.r_[-1.0, np.zeros(8)]

#: Awkward stamps: the epoch, just below and at a second, the last ns a Time holds, and more.
STAMPS = np.array([0, 1, 999_999_999, 1_000_000_000, 1_719_687_296_123_456_789,
                   1_700_000_000_999_999_999, MAX_STAMP_NS - 999_999_999, MAX_STAMP_NS],
                  dtype=np.int64)


def reference_payload(stamp: int, frame_id: str, accel: np.ndarray, gyro: np.ndarray,
                      accel_cov: np.ndarray, gyro_cov: np.ndarray) -> bytes:
    """Return rosbags' serialisation of the Imu message ``write_imu_bag`` would build."""
    sec, nanosec = divmod(int(stamp), 1_000_000_000)
    msg = T[IMU](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nanosec), frame_id=frame_id),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=0.0),
        orientation_covariance=ORIENTATION_COV,
        angular_velocity=T['geometry_msgs/msg/Vector3'](x=gyro[0], y=gyro[1], z=gyro[2]),
        angular_velocity_covariance=np.asarray(gyro_cov, dtype=np.float64).reshape(9),
        linear_acceleration=T['geometry_msgs/msg/Vector3'](x=accel[0], y=accel[1], z=accel[2]),
        linear_acceleration_covariance=np.asarray(accel_cov, dtype=np.float64).reshape(9))
    return bytes(TYPESTORE.serialize_cdr(msg, IMU))


def values(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (accel, gyro) with awkward floats: -0.0, tiny, huge, subnormal and plain ones."""
    rng = np.random.default_rng(seed)
    accel = rng.normal(0.0, 3.0, (n, 3)) + [0.0, 0.0, 9.81]
    gyro = rng.normal(0.0, 0.5, (n, 3))
    special = np.array([-0.0, 5e-324, -1e300, 1e-310, 2.0**-1074, 123456.789])
    accel.flat[:min(accel.size, special.size)] = special[:accel.size]
    gyro.flat[-min(gyro.size, special.size):] = special[:gyro.size]
    return accel, gyro


@pytest.mark.parametrize('frame_id', ['', 'a', 'ab', 'imu', 'imu_', 'imu_l', 'imu_li',
                                      'imu_lin', 'imu_link', 'imu_link9', 'phone/imu_link',
                                      'x' * 16, 'y' * 23])
def test_rows_equal_rosbags(frame_id: str) -> None:
    """Every row is rosbags' serialize_cdr of the same message, for every length mod 8."""
    n = STAMPS.shape[0]
    accel, gyro = values(n, len(frame_id))
    acov = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, -0.002], [0.0, -0.002, 0.03]])
    gcov = np.diag([1e-5, 2e-5, 0.0])
    rows = pack_imu_payloads(STAMPS, frame_id, accel, gyro, acov, gcov, ORIENTATION_COV)
    assert rows.dtype == np.uint8 and rows.shape == (n, payload_size(frame_id.encode()))
    for i in range(n):
        want = reference_payload(int(STAMPS[i]), frame_id, accel[i], gyro[i], acov, gcov)
        assert rows[i].tobytes() == want, (frame_id, i)


@pytest.mark.parametrize('length', range(9))
def test_padding_is_zeros(length: int) -> None:
    """The bytes between the frame id's NUL and the first float are zeros, as rosbags'."""
    frame_id = 'f' * length
    accel, gyro = values(3, length)
    rows = pack_imu_payloads(STAMPS[:3], frame_id, accel, gyro, np.eye(3), np.eye(3),
                             ORIENTATION_COV)
    end = 16 + length + 1
    start = 4 + align(12 + length + 1, 8)
    assert start - end == (-(12 + length + 1)) % 8
    assert not rows[:, end:start].any()
    assert rows[:, :4].tolist() == [[0, 1, 0, 0]] * 3
    want = reference_payload(int(STAMPS[0]), frame_id, accel[0], gyro[0], np.eye(3), np.eye(3))
    assert want[end:start] == bytes(start - end)


def test_decoder_reads_the_rows_back() -> None:
    """The numpy decoder of imu_cdr gives back the stamps, values and covariances."""
    accel, gyro = values(STAMPS.shape[0], 3)
    acov, gcov = np.diag([1.0, 2.0, 3.0]), np.diag([4.0, 5.0, 6.0])
    rows = pack_imu_payloads(STAMPS, 'imu_link', accel, gyro, acov, gcov, ORIENTATION_COV)
    d = decode_imu_payloads([r.tobytes() for r in rows])
    assert d.rest.size == 0 and d.frame_id == 'imu_link'
    assert np.array_equal(d.stamp_ns, STAMPS)
    assert np.array_equal(d.accel, accel) and np.array_equal(d.gyro, gyro)
    assert np.array_equal(d.covariances[0], acov) and np.array_equal(d.covariances[1], gcov)
    assert np.array_equal(d.covariances[2].ravel(), ORIENTATION_COV)


def test_refuses_bad_input() -> None:
    """Stamps a Time cannot hold and mismatched shapes are refused; no rows is fine."""
    accel, gyro = values(2, 0)
    for bad in ([-1, 0], [0, MAX_STAMP_NS + 1]):
        with pytest.raises(ValueError, match='builtin_interfaces/Time'):
            pack_imu_payloads(np.array(bad), 'imu', accel, gyro, np.eye(3), np.eye(3),
                              ORIENTATION_COV)
    with pytest.raises(ValueError, match='need stamps'):
        pack_imu_payloads(np.array([0, 1, 2]), 'imu', accel, gyro, np.eye(3), np.eye(3),
                          ORIENTATION_COV)
    empty = pack_imu_payloads(np.zeros(0, dtype=np.int64), 'imu', np.zeros((0, 3)),
                              np.zeros((0, 3)), np.eye(3), np.eye(3), ORIENTATION_COV)
    assert empty.shape == (0, payload_size(b'imu'))


def recording(n: int, seed: int = 0, awkward: bool = True) -> ImuRecording:
    """Return a recording with jittered stamps and (unless not ``awkward``) awkward values."""
    rng = np.random.default_rng(seed)
    stamps = 1_719_687_296_999_999_000 + np.arange(n, dtype=np.int64) * 10_000_000 \
        + rng.integers(0, 1000, n)
    accel, gyro = values(n, seed)
    if not awkward:
        accel, gyro = rng.normal(0.0, 0.1, (n, 3)) + [0, 0, 9.81], rng.normal(0, 0.01, (n, 3))
    return ImuRecording(stamp_ns=stamps, accel=accel, gyro=gyro, source_format='generic',
                        time_base='synthetic', sources=('x.csv',))


@pytest.mark.parametrize('chunk', [7, 10_000])
def test_bag_payloads_equal_the_message_objects(tmp_path: Path, chunk: int,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """write_imu_bag stores rosbags' serialisation of each message, in order, chunk or not."""
    monkeypatch.setattr(bag_writer, 'WRITE_CHUNK', chunk)
    rec = recording(1001, seed=chunk)
    acov = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.002], [0.0, 0.002, 0.03]])
    gcov = np.diag([1e-5, 2e-5, 3e-5])
    calls: list[tuple[int, int]] = []
    out = tmp_path / 'bag'
    write_imu_bag(out, rec, frame_id='phone', accel_cov=acov, gyro_cov=gcov,
                  progress=lambda done, total: calls.append((done, total)))
    with Reader(out) as reader:
        got = [(t, bytes(raw)) for _, t, raw in reader.messages()]
    want = [(int(rec.stamp_ns[i]), reference_payload(int(rec.stamp_ns[i]), 'phone',
                                                     rec.accel[i], rec.gyro[i], acov, gcov))
            for i in range(len(rec))]
    assert got == want
    # Progress as before: every 5 messages (n // 200), then (n, n).
    assert calls == [(k, 1001) for k in range(5, 1001, 5)] + [(1001, 1001)]
    # The independent reader decodes the same messages.
    decoded = read_ros2_messages(next(out.glob('*.mcap')))
    assert [d.log_time_ns for d in decoded] == rec.stamp_ns.tolist()
    last = decoded[-1].ros_msg
    assert [last.angular_velocity.x, last.angular_velocity.y, last.angular_velocity.z] \
        == rec.gyro[-1].tolist()


def test_estimated_covariance_and_one_sample(tmp_path: Path) -> None:
    """Estimated covariances and a single sample (zero covariances) are written exactly."""
    from imu_planar_odom.io.noise import estimate_rest_covariance
    rec = recording(300, seed=4, awkward=False)
    write_imu_bag(tmp_path / 'a', rec)
    acov, gcov = estimate_rest_covariance(rec.stamp_ns, rec.accel, rec.gyro)
    with Reader(tmp_path / 'a') as reader:
        raw = [bytes(r) for _, _, r in reader.messages()]
    assert raw[17] == reference_payload(int(rec.stamp_ns[17]), 'imu_link', rec.accel[17],
                                        rec.gyro[17], acov, gcov)
    one = ImuRecording(stamp_ns=rec.stamp_ns[:1], accel=rec.accel[:1], gyro=rec.gyro[:1],
                       source_format='generic')
    write_imu_bag(tmp_path / 'b', one)
    with Reader(tmp_path / 'b') as reader:
        raw = [bytes(r) for _, _, r in reader.messages()]
    assert raw == [reference_payload(int(one.stamp_ns[0]), 'imu_link', one.accel[0],
                                     one.gyro[0], np.zeros((3, 3)), np.zeros((3, 3)))]
