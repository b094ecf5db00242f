"""
``sensor_msgs/msg/Imu`` payloads encoded with numpy, many at once (no per-message objects).

The encoder of :mod:`imu_planar_odom.io.imu_cdr`'s layout, little endian as rosbags and rclpy
write it. One frame id gives one payload length, so N messages are the rows of one (N, size)
uint8 array, built from a numpy structured dtype whose padding bytes are zeros, as rosbags
writes them. See docs/recordings.md, *Message layouts*.
"""

from __future__ import annotations

from imu_planar_odom.io.cdr import align, ENCAPSULATION_LE
from imu_planar_odom.io.imu_cdr import FLOATS, payload_size
import numpy as np

#: Nanoseconds per second.
_NS = 1_000_000_000


def imu_dtype(frame_id: bytes) -> np.dtype:
    """
    Return the structured dtype of one little-endian Imu payload with ``frame_id``.

    :param frame_id: the frame id, UTF-8 bytes without the NUL.
    :returns: a dtype of :func:`~imu_planar_odom.io.imu_cdr.payload_size` bytes whose fields
        are ``encap``, ``sec``, ``nanosec``, ``length``, ``frame``, ``orientation``,
        ``orientation_covariance``, ``angular_velocity``, ``angular_velocity_covariance``,
        ``linear_acceleration`` and ``linear_acceleration_covariance``.
    """
    n = len(frame_id) + 1
    start = 4 + align(12 + n, 8)
    names = ['encap', 'sec', 'nanosec', 'length', 'frame']
    formats: list[object] = [('u1', 4), '<i4', '<u4', '<u4', ('u1', n)]
    offsets = [0, 4, 8, 12, 16]
    for name, count in (('orientation', 4), ('orientation_covariance', 9),
                        ('angular_velocity', 3), ('angular_velocity_covariance', 9),
                        ('linear_acceleration', 3), ('linear_acceleration_covariance', 9)):
        names.append(name)
        formats.append(('<f8', count))
        offsets.append(start)
        start += 8 * count
    assert start == payload_size(frame_id) and start == 4 + align(12 + n, 8) + 8 * FLOATS
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                     'itemsize': start})


def pack_imu_payloads(stamp_ns: np.ndarray, frame_id: str, accel: np.ndarray,
                      gyro: np.ndarray, accel_cov: np.ndarray, gyro_cov: np.ndarray,
                      orientation_cov: np.ndarray) -> np.ndarray:
    """
    Return the CDR payloads of N ``sensor_msgs/msg/Imu`` messages, one per row.

    Each row equals ``TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/Imu')`` of the message with
    ``header.stamp`` = ``stamp_ns[i]``, ``header.frame_id`` = ``frame_id``, an all-zero
    orientation, ``angular_velocity`` = ``gyro[i]``, ``linear_acceleration`` = ``accel[i]``
    and the three covariances (row-major), the same for every message.

    :param stamp_ns: int64, shape (N,), 0 .. 2**31 s (``builtin_interfaces/Time``), ns.
    :param frame_id: ``header.frame_id``.
    :param accel: float64, shape (N, 3), m/s².
    :param gyro: float64, shape (N, 3), rad/s.
    :param accel_cov: 9 values (or 3x3), (m/s²)².
    :param gyro_cov: 9 values (or 3x3), (rad/s)².
    :param orientation_cov: 9 values (or 3x3).
    :returns: uint8, shape (N, payload size): row i is message i's payload.
    :raises ValueError: mismatched shapes, or a stamp outside what ``builtin_interfaces/Time``
        holds.
    """
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    n = stamps.shape[0]
    if stamps.ndim != 1 or np.shape(accel) != (n, 3) or np.shape(gyro) != (n, 3):
        raise ValueError(f'need stamps (N,) and accel, gyro (N, 3), got {stamps.shape}, '
                         f'{np.shape(accel)} and {np.shape(gyro)}')
    sec, nanosec = np.divmod(stamps, _NS)
    if n and (int(sec.min()) < 0 or int(sec.max()) > 2**31 - 1):
        raise ValueError(f'stamps {int(stamps.min())} .. {int(stamps.max())} ns: need 0 .. '
                         f'{(2**31 - 1) * _NS + _NS - 1} ns (builtin_interfaces/Time)')
    frame = frame_id.encode('utf-8')
    dtype = imu_dtype(frame)
    rows = np.zeros(n, dtype=dtype)
    rows['encap'] = np.frombuffer(ENCAPSULATION_LE, dtype=np.uint8)
    rows['sec'] = sec
    rows['nanosec'] = nanosec
    rows['length'] = len(frame) + 1
    rows['frame'] = np.frombuffer(frame + b'\x00', dtype=np.uint8)
    rows['orientation_covariance'] = np.asarray(orientation_cov, dtype=np.float64).reshape(9)
    rows['angular_velocity'] = gyro
    rows['angular_velocity_covariance'] = np.asarray(gyro_cov, dtype=np.float64).reshape(9)
    rows['linear_acceleration'] = accel
    rows['linear_acceleration_covariance'] = np.asarray(accel_cov, dtype=np.float64).reshape(9)
    return rows.view(np.uint8).reshape(n, dtype.itemsize)
