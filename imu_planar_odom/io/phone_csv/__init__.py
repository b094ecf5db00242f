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

from imu_planar_odom.io.errors import InputError, MissingSensorError
from imu_planar_odom.io.phone_csv import generic, matlab, phyphox, sensorlog, sensorlogger
from imu_planar_odom.io.phone_csv.detect import detect_format, select_recording
from imu_planar_odom.io.phone_csv.fast_table import NotPlain
from imu_planar_odom.io.phone_csv.inputs import expand_inputs
from imu_planar_odom.io.phone_csv.options import FORMATS, ReadOptions
from imu_planar_odom.io.phone_csv.table import header_summary, Probe, probe, ProgressMeter
from imu_planar_odom.io.recording import ImuRecording
from imu_planar_odom.io.spool import SpoolArena, SpooledRecording

__all__ = ['FORMATS', 'detect_format', 'read_recording']

#: App -> reader of its selected files.
READERS: dict[str, Callable[[Sequence[Probe], ReadOptions, ProgressMeter], ImuRecording]] = {
    'sensorlogger': sensorlogger.read,
    'phyphox': phyphox.read,
    'sensorlog': sensorlog.read,
    'matlab': matlab.read,
    'generic': generic.read,
}

#: App -> reader that can stream its files onto spools (plain tables only).
SPOOLING_READERS = {'sensorlogger': sensorlogger.read, 'phyphox': phyphox.read}


def read_recording(
    inputs: Sequence[Path | str],
    fmt: str = 'auto',
    columns: Mapping[str, str] | None = None,
    accel_unit: str = 'm/s2',
    gyro_unit: str = 'rad/s',
    time_unit: str = 's',
    start_time_ns: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    spools: SpoolArena | None = None,
) -> ImuRecording | SpooledRecording:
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
    :param spools: for a Sensor Logger or phyphox export of plain tables (the usual case),
        stream the files a block at a time onto these spools and return the merged samples
        on disk (:class:`SpooledRecording`), so memory does not grow with the recording.
        Other formats, and files with anything the fast parser does not take (quotes, blank
        lines, a bad cell; see :mod:`.fast_table`), are read into memory as without it, and
        so are exports with bad data, so that the error names its file and line.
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
    if spools is not None and fmt in SPOOLING_READERS:
        spooled = _read_spooled(fmt, chosen, opts, meter, spools)
        if spooled is not None:
            return _with_ignored(spooled, ignored, meter)
        meter.rewind(0)
    try:
        rec = READERS[fmt](chosen, opts, meter)
    except MissingSensorError as err:
        if not ignored:
            raise
        # The sensor may be in a file whose header no app's reader recognised: show it.
        unread = [p for p in probes if p.label in ignored]
        raise MissingSensorError(err.path, f'{err.message}; files not recognised (ignored): '
                                 f'{header_summary(unread)}', err.line) from err
    result = _with_ignored(rec, ignored, meter)
    assert isinstance(result, ImuRecording)
    return result


def _read_spooled(fmt: str, chosen: Sequence[Probe], opts: ReadOptions, meter: ProgressMeter,
                  spools: SpoolArena) -> SpooledRecording | None:
    """
    Return the recording streamed onto ``spools``, or None when it must be read in memory.

    None for a file that is not a plain table, for a temporary file that cannot be written,
    and for any bad input: reading again in memory raises the error at its file and line
    (the same rules decide, so a recording the in-memory reader accepts is never refused
    here). Every spool but the result's is removed.
    """
    try:
        rec = SPOOLING_READERS[fmt](chosen, opts, meter, spools)
    except (NotPlain, InputError, OSError):
        # OSError: a temporary file could not be made or written (a read-only or full
        # folder); the in-memory reading needs none, and the writer reports the folder.
        spools.close()
        return None
    except BaseException:
        spools.close()
        raise
    assert isinstance(rec, SpooledRecording)
    spools.close(keep=rec.spool)
    return rec


def _with_ignored(rec: ImuRecording | SpooledRecording, ignored: Sequence[str],
                  meter: ProgressMeter) -> ImuRecording | SpooledRecording:
    """Finish the progress and add the note about the files ignored."""
    meter.finish()
    if not ignored:
        return rec
    shown = ', '.join(ignored[:5]) + (f', ... ({len(ignored)} files)'
                                      if len(ignored) > 5 else '')
    return rec.with_note(f'ignored {shown}')
