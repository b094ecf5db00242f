"""
Read ``sensor_msgs/msg/Imu`` messages from a rosbag2 bag into an :class:`ImuRecording`.

Through rosbags' public reader (:class:`rosbags.highlevel.AnyReader`); payloads of one layout
are decoded by :mod:`~imu_planar_odom.io.imu_cdr`, a chunk at a time, any other by rosbags. A
damaged bag raises :class:`BagError` with one line naming the bag. See docs/recordings.md,
*Reading bags*.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
import functools
from pathlib import Path
from typing import TYPE_CHECKING

from imu_planar_odom.io.errors import BagError
from imu_planar_odom.io.imu_cdr import decode_imu_payloads
from imu_planar_odom.io.recording import ImuRecording
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2 import ReaderError
from rosbags.typesys import get_typestore, Stores

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

IMU_TYPE = 'sensor_msgs/msg/Imu'

#: Storage files rosbags reads without a metadata.yaml, by suffix.
STORAGE_SUFFIXES = ('.mcap', '.db3')

#: Characters of a rosbags error message kept in a BagError.
REASON_CHARS = 300

#: Messages whose payloads are held and decoded at a time while reading.
DECODE_CHUNK = 65536


@functools.cache
def _jazzy_typestore() -> Typestore:
    """Return the Jazzy typestore (built on first use: it costs tens of ms to import)."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class ImuCovariances:
    """
    The covariances of the first Imu message, 3x3 float64, row-major as in the message.

    :param accel: linear acceleration covariance, (m/s²)².
    :param gyro: angular velocity covariance, (rad/s)².
    :param orientation: orientation covariance, rad² (element [0, 0] = -1: no orientation).
    """

    accel: np.ndarray
    gyro: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True)
class ImuBag:
    """
    An Imu topic read from a bag.

    :param recording: the samples; ``stamp_ns`` from ``header.stamp``, ``source_format`` =
        ``'bag'``, in log-time order.
    :param log_time_ns: int64, shape (N,), the bag's receive (log) time of each message, ns;
        what a replay should pace itself by.
    :param frame_id: ``header.frame_id`` of the first message.
    :param topic: the topic read.
    :param covariances: the covariances of the first message.
    """

    recording: ImuRecording
    log_time_ns: np.ndarray
    frame_id: str
    topic: str
    covariances: ImuCovariances


def is_bag(path: Path | str) -> bool:
    """Return True when ``path`` is a rosbag2 directory or a bare storage file."""
    path = Path(path)
    if path.is_dir():
        return (path / 'metadata.yaml').is_file()
    return path.suffix in STORAGE_SUFFIXES


def _check_path(path: Path) -> None:
    """Raise BagError unless ``path`` looks like something rosbags can open."""
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if is_bag(path):
        return
    if path.is_dir():
        raise BagError(f'{path}: not a rosbag2 directory (it has no metadata.yaml)')
    raise BagError(f'{path}: not a rosbag2 bag (expected a directory with metadata.yaml or '
                   f'a {" or ".join(STORAGE_SUFFIXES)} storage file)')


def _reason(err: BaseException) -> str:
    """Return an exception's message on one line, cut to :data:`REASON_CHARS` characters."""
    text = ' '.join(str(err).split()) or type(err).__name__
    if not isinstance(err, (AnyReaderError, ReaderError, OSError)):
        text = f'{type(err).__name__}: {text}'
    return text if len(text) <= REASON_CHARS else text[:REASON_CHARS - 4] + ' ...'


@contextmanager
def _open(path: Path) -> Iterator[AnyReader]:
    """Open ``path`` with rosbags' AnyReader, turning any error of it into BagError."""
    _check_path(path)
    try:
        try:
            # Bags written by rosbag2 since Iron, and by csv2bag, carry their definitions.
            reader = AnyReader([path])
            reader.open()
        except AnyReaderError:
            # Perhaps a bag without them: again with the Jazzy types (built only then: they
            # cost tens of ms). Any other refusal comes again, and is reported.
            reader = AnyReader([path], default_typestore=_jazzy_typestore())
            reader.open()
    except Exception as err:  # rosbags' parsers raise anything on damaged bytes
        raise BagError(f'{path}: cannot open as a rosbag2 bag: {_reason(err)}') from err
    try:
        yield reader
    finally:
        reader.close()


def _topics(reader: AnyReader) -> dict[str, str]:
    """Return topic -> msgtype, sorted by topic ('?' when connections disagree)."""
    return {name: info.msgtype or '?' for name, info in sorted(reader.topics.items())}


def _describe(topics: dict[str, str]) -> str:
    """Return 'topic (type), ...' or 'none' for an error message."""
    if not topics:
        return 'none'
    return ', '.join(f'{name} ({typ})' for name, typ in topics.items())


def _pick_topic(path: Path, topics: dict[str, str], topic: str | None) -> str:
    """Return the Imu topic to read, or raise BagError saying why there is none."""
    if topic is not None:
        if topic not in topics:
            raise BagError(f'{path}: no topic {topic}; topics present: {_describe(topics)}')
        if topics[topic] != IMU_TYPE:
            raise BagError(f'{path}: topic {topic} is {topics[topic]}, not {IMU_TYPE}')
        return topic
    imu = [name for name, typ in topics.items() if typ == IMU_TYPE]
    if not imu:
        raise BagError(f'{path}: no {IMU_TYPE} topic; topics present: {_describe(topics)}')
    if len(imu) > 1:
        raise BagError(f'{path}: several {IMU_TYPE} topics: {", ".join(imu)}; pick one '
                       '(topic=..., --topic)')
    return imu[0]


def read_imu_bag(path: Path, topic: str | None = None) -> ImuBag:
    """
    Read one ``sensor_msgs/msg/Imu`` topic of a bag into arrays, sorted by log time.

    ``stamp_ns`` is ``header.stamp`` (UTC epoch ns as recorded), ``accel`` the
    ``linear_acceleration`` (m/s², phone frame) and ``gyro`` the ``angular_velocity`` (rad/s).
    Messages are ordered by log time (stable for equal times); if the header stamps are not
    strictly increasing in that order, a note says so.

    :param path: a rosbag2 directory or a bare ``.mcap``/``.db3`` storage file.
    :param topic: the topic to read; None picks the only Imu topic.
    :returns: the samples, log times, frame id, topic and first covariances.
    :raises BagError: not a bag, unreadable, no or several Imu topics, the named topic missing
        or not Imu, or no messages on it.
    """
    path = Path(path)
    with _open(path) as reader:
        topics = _topics(reader)
        name = _pick_topic(path, topics, topic)
        conns: list[Connection] = [c for c in reader.connections if c.topic == name]
        try:
            raw = _decode(reader, conns)
        except Exception as err:  # as in _open: damaged bytes raise anything
            raise BagError(f'{path}: cannot read topic {name} (truncated or corrupted?): '
                           f'{_reason(err)}') from err
    if raw is None:
        raise BagError(f'{path}: topic {name} has no messages')
    log_arr, stamp_arr, accel, gyro, frames, cov = raw
    if log_arr.size < 2 or (np.diff(log_arr) >= 0).all():
        order: slice | np.ndarray = slice(None)  # in log-time order (a recorder writes it so)
        first = frames[0]
    else:
        order = np.argsort(log_arr, kind='stable')
        first = frames[int(order[0])]
    stamp_arr = stamp_arr[order]
    notes: list[str] = []
    if stamp_arr.size > 1 and not (np.diff(stamp_arr) > 0).all():
        bad = int((np.diff(stamp_arr) <= 0).sum())
        notes.append(f'{bad} header stamps do not increase in log-time order')
    if len(set(frames)) > 1:
        notes.append(f'several frame_ids on {name}: {", ".join(sorted(set(frames)))}; using '
                     f'the first, {first}')
    rec = ImuRecording(
        stamp_ns=stamp_arr,
        accel=accel[order],
        gyro=gyro[order],
        source_format='bag',
        time_base=f'header.stamp of each {IMU_TYPE} message on {name} (UTC epoch ns as '
                  'recorded)',
        sources=(str(path),),
        notes=tuple(notes),
    )
    return ImuBag(recording=rec, log_time_ns=log_arr[order], frame_id=first,
                  topic=name, covariances=cov)


#: Log times and stamps (int64 ns), accel and gyro ((N, 3)), frame ids, first covariances.
_Decoded = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str], ImuCovariances]


def _covariances(msg: object) -> ImuCovariances:
    """Return the covariances of a deserialised Imu message."""
    return ImuCovariances(
        accel=np.asarray(msg.linear_acceleration_covariance, dtype=np.float64).reshape(3, 3),
        gyro=np.asarray(msg.angular_velocity_covariance, dtype=np.float64).reshape(3, 3),
        orientation=np.asarray(msg.orientation_covariance, dtype=np.float64).reshape(3, 3))


def _fields(msg: object) -> tuple[int, tuple[float, float, float], tuple[float, float, float],
                                  str]:
    """Return the stamp (ns), accel, gyro and frame id of a deserialised Imu message."""
    st = msg.header.stamp
    a, g = msg.linear_acceleration, msg.angular_velocity
    return (st.sec * 1_000_000_000 + st.nanosec, (a.x, a.y, a.z), (g.x, g.y, g.z),
            str(msg.header.frame_id))


def _decode(reader: AnyReader, conns: list[Connection]) -> _Decoded | None:
    """
    Return the messages of ``conns`` as arrays, or None when there are none.

    rosbags' reader yields the raw payloads in its order (log time), whatever the storage and
    compression; they are decoded :data:`DECODE_CHUNK` at a time (:func:`_decode_chunk`), so
    the payloads held stay those of one chunk.

    :returns: log times and header stamps (int64 ns), accel and gyro ((N, 3) float64), the
        frame id of each message and the covariances of the first, in the bag's order.
    :raises Exception: whatever rosbags or numpy raise on damaged messages (e.g. a corrupted
        message definition without the fields of an Imu); the caller turns it into BagError.
    """
    parts: list[_Decoded] = []
    log_times: list[int] = []
    raws: list[bytes] = []
    for _, log_time, raw in reader.messages(connections=conns):
        log_times.append(log_time)
        raws.append(raw)
        if len(raws) == DECODE_CHUNK:
            parts.append(_decode_chunk(reader, log_times, raws))
            log_times, raws = [], []
    if raws:
        parts.append(_decode_chunk(reader, log_times, raws))
    if not parts:
        return None
    logs, stamps, accel, gyro, frames, covs = zip(*parts)
    return (np.concatenate(logs), np.concatenate(stamps), np.concatenate(accel),
            np.concatenate(gyro), [frame for chunk in frames for frame in chunk], covs[0])


def _decode_chunk(reader: AnyReader, log_times: list[int], raws: list[bytes]) -> _Decoded:
    """
    Return some Imu messages (at least one) as arrays, the covariances of the first.

    The payloads that share one layout (one frame id, one length:
    :mod:`imu_planar_odom.io.imu_cdr`) are decoded with numpy; any other is deserialised by
    rosbags.
    """
    n = len(raws)
    dec = decode_imu_payloads(raws)
    stamps = np.zeros(n, dtype=np.int64)
    accel = np.zeros((n, 3), dtype=np.float64)
    gyro = np.zeros((n, 3), dtype=np.float64)
    frames = [''] * n
    cov = None
    if dec.index.size:
        stamps[dec.index], accel[dec.index], gyro[dec.index] = dec.stamp_ns, dec.accel, dec.gyro
        for i in dec.index.tolist():
            frames[i] = dec.frame_id
        if dec.index[0] == 0:
            assert dec.covariances is not None
            cov = ImuCovariances(*dec.covariances)
    for i in dec.rest.tolist():
        msg = reader.deserialize(raws[i], IMU_TYPE)
        if i == 0:
            cov = _covariances(msg)
        stamps[i], accel[i], gyro[i], frames[i] = _fields(msg)
    assert cov is not None
    return np.asarray(log_times, dtype=np.int64), stamps, accel, gyro, frames, cov
