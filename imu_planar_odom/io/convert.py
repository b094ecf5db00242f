"""
:func:`csv2bag`: a phone-app IMU export (CSV) to a rosbag2 MCAP bag of ``sensor_msgs/msg/Imu``.

The library function behind the ``csv2bag`` command (:mod:`imu_planar_odom.cli.csv2bag`): read
the export into memory (:func:`~imu_planar_odom.io.phone_csv.read_recording`), then write it
(:func:`~imu_planar_odom.io.bag_writer.write_imu_bag`). See docs/recordings.md, *csv2bag*.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from imu_planar_odom.io.bag_writer import BagSummary, write_imu_bag
from imu_planar_odom.io.phone_csv import read_recording
from imu_planar_odom.io.recording import ImuRecording
import numpy as np

_Progress = Callable[[int, int], None]
_Reader = Callable[..., ImuRecording]


def csv2bag(inputs: Sequence[Path | str], out: Path, *, fmt: str = 'auto',
            columns: Mapping[str, str] | None = None, accel_unit: str = 'm/s2',
            gyro_unit: str = 'rad/s', time_unit: str = 's', start_time_ns: int | None = None,
            topic: str = '/imu', frame_id: str = 'imu_link',
            accel_cov: np.ndarray | None = None, gyro_cov: np.ndarray | None = None,
            force: bool = False, read_progress: _Progress | None = None,
            write_progress: _Progress | None = None,
            reader: _Reader | None = None) -> tuple[ImuRecording, BagSummary]:
    """
    Read a phone export into memory and write it as a rosbag2 MCAP bag of Imu messages.

    :param inputs: the export's files or folder.
    :param out: the rosbag2 directory to create.
    :param fmt: ``'auto'`` or a format name of the reader.
    :param columns: generic format: keys t, ax, ay, az, gx, gy, gz -> header names.
    :param accel_unit: generic format: ``'m/s2'`` or ``'g'``.
    :param gyro_unit: generic format: ``'rad/s'`` or ``'deg/s'``.
    :param time_unit: generic format: time column unit, ``'s'``, ``'ms'``, ``'us'`` or ``'ns'``.
    :param start_time_ns: UTC epoch ns of relative time 0 for exports without an absolute start.
    :param topic: the Imu topic.
    :param frame_id: ``header.frame_id``.
    :param accel_cov: 3x3 linear acceleration covariance, (m/s²)²; None estimates it.
    :param gyro_cov: 3x3 angular velocity covariance, (rad/s)²; None estimates it.
    :param force: replace an existing ``out``.
    :param read_progress: ``progress(done, total)`` while reading (bytes).
    :param write_progress: ``progress(done, total)`` while writing (messages).
    :param reader: the CSV reader (default :func:`~imu_planar_odom.io.phone_csv.read_recording`),
        called with ``inputs`` and the format options as keywords.
    :returns: the recording read and what was written.
    :raises IoError: bad input (InputError, naming file and line), bad options, or an output
        that exists without ``force`` or cannot be written.
    """
    rec = (reader or read_recording)(
        inputs, fmt=fmt, columns=columns, accel_unit=accel_unit, gyro_unit=gyro_unit,
        time_unit=time_unit, start_time_ns=start_time_ns, progress=read_progress)
    summary = write_imu_bag(out, rec, topic=topic, frame_id=frame_id, accel_cov=accel_cov,
                            gyro_cov=gyro_cov, force=force, progress=write_progress)
    return rec, summary
