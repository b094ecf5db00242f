"""
Phone-app CSV readers: one recording (export folder, zip, or CSV files) to an ImuRecording.

Supported apps (:data:`FORMATS`): Sensor Logger, phyphox, SensorLog, MATLAB Mobile, and a
generic CSV with a caller-given column mapping. ``fmt='auto'`` tells the app from headers and
file names. Everything ends in the ROS convention of :mod:`imu_planar_odom.io.recording`:
specific force in m/s² (+9.81 on z face-up), angular rate in rad/s, on one strictly
increasing int64 UTC-ns time base (the gyroscope's stamps; see :mod:`.merge`).

Bad input raises :class:`~imu_planar_odom.io.errors.InputError` (or a subclass) naming the
file and the 1-based line.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from imu_planar_odom.io.errors import MissingSensorError
from imu_planar_odom.io.phone_csv import generic, matlab, phyphox, sensorlog, sensorlogger
from imu_planar_odom.io.phone_csv.detect import detect_format, select_recording
from imu_planar_odom.io.phone_csv.dialect import header_summary, Probe, probe
from imu_planar_odom.io.phone_csv.inputs import expand_inputs
from imu_planar_odom.io.phone_csv.options import FORMATS, ReadOptions
from imu_planar_odom.io.phone_csv.table import ProgressMeter
from imu_planar_odom.io.recording import ImuRecording

__all__ = ['FORMATS', 'detect_format', 'read_recording']

#: App -> reader of its selected files.
READERS: dict[str, Callable[[Sequence[Probe], ReadOptions, ProgressMeter], ImuRecording]] = {
    'sensorlogger': sensorlogger.read,
    'phyphox': phyphox.read,
    'sensorlog': sensorlog.read,
    'matlab': matlab.read,
    'generic': generic.read,
}


def read_recording(
    inputs: Sequence[Path | str],
    fmt: str = 'auto',
    columns: Mapping[str, str] | None = None,
    accel_unit: str = 'm/s2',
    gyro_unit: str = 'rad/s',
    time_unit: str = 's',
    start_time_ns: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ImuRecording:
    """
    Read one phone recording into an :class:`ImuRecording`.

    :param inputs: an export folder, a zip of it, or its CSV files.
    :param fmt: ``'auto'`` or one of :data:`FORMATS`.
    :param columns: generic only: keys ``t, ax, ay, az, gx, gy, gz`` -> header names.
    :param accel_unit: generic only: ``'g'`` or ``'m/s2'``.
    :param gyro_unit: generic only: ``'rad/s'`` or ``'deg/s'``.
    :param time_unit: generic only: ``'s'``, ``'ms'``, ``'us'`` or ``'ns'``.
    :param start_time_ns: UTC epoch ns of relative time 0 when the export gives no absolute
        start; otherwise the file's modification time is used (``time_base`` says which).
    :param progress: called as ``progress(bytes_done, bytes_total)`` about every MB.
    :returns: the merged recording, on the gyroscope's stamps.
    :raises OptionError: an unknown format or unit, or an incomplete generic mapping.
    :raises UnknownFormatError: no app's headers were recognised (the message lists them).
    :raises MultipleRecordingsError: the input holds several recordings (listed).
    :raises MissingSensorError: the accelerometer or the gyroscope is missing.
    :raises InputError: bad data, at ``file:line``.
    """
    opts = ReadOptions(fmt=fmt, columns=dict(columns or {}), accel_unit=accel_unit,
                       gyro_unit=gyro_unit, time_unit=time_unit, start_time_ns=start_time_ns)
    probes = [probe(s) for s in expand_inputs(inputs)]
    if fmt == 'generic':
        chosen, ignored = tuple(probes), ()
    else:
        selection = select_recording(probes, fmt)
        fmt, chosen, ignored = selection.fmt, selection.probes, selection.ignored
    meter = ProgressMeter(sum(p.source.size for p in chosen), progress)
    try:
        rec = READERS[fmt](chosen, opts, meter)
    except MissingSensorError as err:
        if not ignored:
            raise
        # The sensor may be in a file whose header no app's reader recognised: show it.
        unread = [p for p in probes if p.label in ignored]
        raise MissingSensorError(err.path, f'{err.message}; files not recognised (ignored): '
                                 f'{header_summary(unread)}', err.line) from err
    meter.finish()
    if not ignored:
        return rec
    shown = ', '.join(ignored[:5]) + (f', ... ({len(ignored)} files)'
                                      if len(ignored) > 5 else '')
    return rec.with_note(f'ignored {shown}')
