"""The numpy Imu decoder equals rosbags' decoding, whatever the frame id and endianness."""

from __future__ import annotations

from imu_planar_odom.io.imu_cdr import decode_imu_payloads, payload_size
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def imu(frame: str, k: int, rng: np.random.Generator) -> object:
    def vec(v: np.ndarray) -> object:
        return T['geometry_msgs/msg/Vector3'](x=v[0], y=v[1], z=v[2])
    return T['sensor_msgs/msg/Imu'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=1_700_000_000 + k, nanosec=k * 1_000_003 % 10**9), frame_id=frame),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.r_[-1.0, np.zeros(8)],
        angular_velocity=vec(rng.normal(0, 1, 3)),
        angular_velocity_covariance=np.diag(rng.uniform(0, 1, 3)).ravel(),
        linear_acceleration=vec(rng.normal(0, 9, 3)),
        linear_acceleration_covariance=np.diag(rng.uniform(0, 1, 3)).ravel())


@pytest.mark.parametrize('frame', ['', 'a', 'ab', 'imu', 'imu_', 'imu_l', 'imu_li', 'imu_lin',
                                   'imu_link', 'phone/imu_link'])
@pytest.mark.parametrize('little', [True, False])
def test_equals_rosbags(frame: str, little: bool) -> None:
    rng = np.random.default_rng(len(frame))
    msgs = [imu(frame, k, rng) for k in range(50)]
    raw = [bytes(TS.serialize_cdr(m, 'sensor_msgs/msg/Imu', little_endian=little))
           for m in msgs]
    assert all(len(r) == payload_size(frame.encode()) for r in raw)
    d = decode_imu_payloads(raw)
    assert d.rest.size == 0 and d.frame_id == frame and np.array_equal(d.index, np.arange(50))
    back = [TS.deserialize_cdr(r, 'sensor_msgs/msg/Imu') for r in raw]
    assert np.array_equal(d.stamp_ns, [b.header.stamp.sec * 10**9 + b.header.stamp.nanosec
                                       for b in back])
    a = [[b.linear_acceleration.x, b.linear_acceleration.y, b.linear_acceleration.z]
         for b in back]
    w = [[b.angular_velocity.x, b.angular_velocity.y, b.angular_velocity.z] for b in back]
    assert np.array_equal(d.accel, a) and np.array_equal(d.gyro, w)
    assert np.array_equal(d.covariances[0].ravel(), back[0].linear_acceleration_covariance)
    assert np.array_equal(d.covariances[1].ravel(), back[0].angular_velocity_covariance)
    assert np.array_equal(d.covariances[2].ravel(), back[0].orientation_covariance)


def test_other_frames_and_lengths_are_left_to_rosbags() -> None:
    rng = np.random.default_rng(1)
    raw = [bytes(TS.serialize_cdr(imu(f, k, rng), 'sensor_msgs/msg/Imu'))
           for k, f in enumerate(['imu', 'imu', 'imx', 'imu_link', 'imu'])]
    d = decode_imu_payloads(raw)
    assert d.index.tolist() == [0, 1, 4] and d.rest.tolist() == [2, 3]
    assert decode_imu_payloads([b'\x00\x01\x00\x00garbage']).rest.tolist() == [0]
    assert decode_imu_payloads([]).index.size == 0
