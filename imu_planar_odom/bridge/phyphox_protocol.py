"""
phyphox's remote access, read: the answers of ``/config``, ``/get`` and ``/time``, parsed.

What the answers mean, and nothing that waits: the sensors' buffers, the ``/get`` query and its
answer aligned into rows ``(t, x, y, z)`` (experiment time, s; m/s² or rad/s, phone frame), the
rows not received before, the ``/time`` events. Malformed answers raise :class:`PhyphoxError`,
naming the endpoint and the field. The protocol: docs/phyphox_protocol.md.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math
from typing import Any
from urllib.parse import quote

from imu_planar_odom.bridge.json_text import load, show

#: One aligned row of an answer: (t, experiment time s; x, y, z), possibly non-finite.
Row = tuple[float, float, float, float]

#: The ``/config`` sources read: acceleration with g (m/s²) and angular rate (rad/s).
ACCEL_SOURCE = 'accelerometer'
GYRO_SOURCE = 'gyroscope'

#: The experiment file that records both, relative to the package's share directory.
EXPERIMENT_FILE = 'config/imu_planar_odom.phyphox'

#: Components a sensor input must map to buffers.
COMPONENTS = ('t', 'x', 'y', 'z')

#: Characters of an offending value or body shown in a :class:`PhyphoxError` message.
SHOW_MAX = 80


class PhyphoxError(Exception):
    """
    An answer of phyphox that does not fit: not JSON, not the schema, or the wrong experiment.

    :param message: one line naming the endpoint, the field and what was found.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def decode_json(body: bytes, what: str) -> Any:
    """
    Return the JSON document of an answer.

    :param body: the answer's body.
    :param what: the endpoint, for messages (``'/get'``).
    :raises PhyphoxError: empty, not UTF-8 text, or not JSON.
    """
    try:
        return load(body)
    except ValueError as err:
        raise PhyphoxError(f'{what}: answer {err}; expected JSON') from err


# -- /config ------------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorBuffers:
    """
    The buffers one sensor input of the experiment writes, by name.

    :param source: the input's source (``'accelerometer'``, ``'gyroscope'``).
    :param t: buffer of the experiment time, s; ``x``, ``y``, ``z`` those of the values (m/s²
        or rad/s, phone frame).
    """

    source: str
    t: str
    x: str
    y: str
    z: str

    @property
    def names(self) -> tuple[str, str, str, str]:
        """Return the buffer names in row order: t, x, y, z."""
        return (self.t, self.x, self.y, self.z)


@dataclass(frozen=True)
class PhyphoxConfig:
    """
    What :func:`parse_config` takes from ``/config``.

    :param crc32: the experiment file's checksum (hex), ``''`` if the app sends none.
    :param title: the experiment's title.
    :param accel: the accelerometer's buffers (acceleration with g, m/s²).
    :param gyro: the gyroscope's buffers (rad/s).
    """

    crc32: str
    title: str
    accel: SensorBuffers
    gyro: SensorBuffers


def _input_buffers(i: int, entry: Any) -> tuple[str, dict[str, str]]:
    """Return one ``/config`` input's source and component -> buffer name."""
    where = f'/config: inputs[{i}]'
    if not isinstance(entry, dict):
        raise PhyphoxError(f'{where}: {show(entry)}; expected an object with "source"')
    source = entry.get('source')
    if not isinstance(source, str):
        raise PhyphoxError(f'{where}.source: {show(source)}; expected a string')
    outputs = entry.get('outputs', [])
    if isinstance(outputs, dict):  # tolerate one object of all components
        outputs = [outputs]
    if not isinstance(outputs, list):
        raise PhyphoxError(f'{where}.outputs: {show(outputs)}; expected a list of objects '
                           'like {"x": "accX"}')
    found: dict[str, str] = {}
    for k, out in enumerate(outputs):
        if not isinstance(out, dict):
            raise PhyphoxError(f'{where}.outputs[{k}]: {show(out)}; expected an object like '
                               '{"x": "accX"}')
        for component, name in out.items():
            if not isinstance(name, str):
                raise PhyphoxError(f'{where}.outputs[{k}].{component}: {show(name)}; '
                                   'expected a buffer name')
            found.setdefault(str(component), name)
    return source, found


def _missing_sensor(title: str, what: str, sources: Sequence[str]) -> PhyphoxError:
    """Return the error for an experiment without the accelerometer or the gyroscope."""
    seen = ', '.join(sources) if sources else 'none'
    hint = ''
    if what == ACCEL_SOURCE and 'linear_acceleration' in sources:
        hint = (' (linear_acceleration is the acceleration without g, which carries no tilt; '
                'the built-in "Acceleration (without g)" records only that)')
    return PhyphoxError(
        f'the phyphox experiment {title!r} has no {what} input with x, y, z and t; its inputs: '
        f'{seen}{hint}. Load {EXPERIMENT_FILE} (installed in share/imu_planar_odom/config) in '
        'phyphox: it records the accelerometer with g and the gyroscope')


def parse_config(doc: Any) -> PhyphoxConfig:
    """
    Find the accelerometer (with g) and the gyroscope in a ``/config`` answer.

    :param doc: the decoded JSON of ``/config``.
    :returns: their buffers, the checksum and the title.
    :raises PhyphoxError: not the schema, or either sensor missing (the message names the
        inputs found and the experiment file to load).
    """
    if not isinstance(doc, dict):
        raise PhyphoxError(f'/config: {show(doc)}; expected an object with "inputs"')
    inputs = doc.get('inputs')
    if not isinstance(inputs, list):
        raise PhyphoxError(f'/config: inputs: {show(inputs)}; expected a list')
    title = doc.get('title')
    title = title if isinstance(title, str) else '(untitled)'
    crc = doc.get('crc32', '')
    crc = str(crc) if isinstance(crc, (str, int)) and not isinstance(crc, bool) else ''
    parsed = [_input_buffers(i, entry) for i, entry in enumerate(inputs)]
    sources = tuple(source for source, _ in parsed)
    chosen: dict[str, SensorBuffers] = {}
    for source, found in parsed:
        if source in (ACCEL_SOURCE, GYRO_SOURCE) and source not in chosen and all(
                c in found for c in COMPONENTS):
            chosen[source] = SensorBuffers(source, found['t'], found['x'], found['y'],
                                           found['z'])
    for what in (ACCEL_SOURCE, GYRO_SOURCE):
        if what not in chosen:
            raise _missing_sensor(title, what, sources)
    return PhyphoxConfig(crc, title, chosen[ACCEL_SOURCE], chosen[GYRO_SOURCE])


def same_experiment(a: PhyphoxConfig, b: PhyphoxConfig) -> bool:
    """Whether two ``/config`` answers name the same experiment and buffers."""
    return (a.crc32, a.accel, a.gyro) == (b.crc32, b.accel, b.gyro)


# -- /get ---------------------------------------------------------------------------------


def app_nudge(threshold: float) -> float:
    """
    Return what current apps add to a ``/get`` threshold before comparing, s.

    ``10**floor(log10(|threshold| / 1e7))``: 1e-6 s at 10..100 s, 1e-4 s at 1000..10000 s;
    0 for a threshold of 0 or a non-finite one.
    """
    if threshold == 0.0 or not math.isfinite(threshold):
        return 0.0
    return 10.0 ** math.floor(math.log10(abs(threshold) / 1e7))


def request_threshold(last_t: float) -> float:
    """
    Return the threshold to send for the values after ``last_t`` (s): the app's nudge taken off.

    At worst some values already received come again, which :func:`new_rows` drops.
    """
    return last_t - app_nudge(last_t)


def get_query(accel: SensorBuffers, gyro: SensorBuffers,
              thresholds: tuple[float | None, float | None]) -> str:
    """
    Return the query of a ``/get`` for both sensors (no leading ``?``).

    ``accX=<thr>|acc_time&accY=...&accZ=...&acc_time=<thr>`` per sensor, as
    docs/phyphox_protocol.md, *Protocol*, says.

    :param accel: the accelerometer's buffers.
    :param gyro: the gyroscope's buffers.
    :param thresholds: per sensor, the greatest experiment time received (s), or None (the
        whole buffers: ``full``).
    """
    parts = []
    for buffers, last_t in ((accel, thresholds[0]), (gyro, thresholds[1])):
        t_name = quote(buffers.t, safe='')
        if last_t is None:
            by_time = on_time = 'full'
        else:
            on_time = repr(float(request_threshold(last_t)))
            by_time = f'{on_time}|{t_name}'
        xyz = (buffers.x, buffers.y, buffers.z)
        parts += [f'{quote(name, safe="")}={by_time}' for name in xyz]
        parts.append(f'{t_name}={on_time}')
    return '&'.join(parts)


@dataclass(frozen=True)
class Status:
    """
    The ``status`` of a ``/get`` answer.

    :param session: the app's session id (``''`` if it sends none).
    :param measuring: whether the measurement runs.
    """

    session: str
    measuring: bool


@dataclass(frozen=True)
class SensorAnswer:
    """
    One sensor's part of a ``/get`` answer, aligned by index.

    :param rows: ``(t, x, y, z)`` of the common prefix of the four buffers, in buffer order;
        null is NaN.
    :param full: the app sent the whole buffers (``updateMode: full``).
    :param unpaired: values beyond the common prefix (in any of the four buffers).
    """

    rows: list[Row]
    full: bool
    unpaired: int


@dataclass(frozen=True)
class GetAnswer:
    """
    A ``/get`` answer, parsed.

    :param status: the experiment's status.
    :param accel: the accelerometer's rows (m/s², with g).
    :param gyro: the gyroscope's rows (rad/s).
    """

    status: Status
    accel: SensorAnswer
    gyro: SensorAnswer


def _value(where: str, v: Any) -> float:
    """Return one buffer value as a float: null (or text that is no number) as NaN."""
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise PhyphoxError(f'{where}: {show(v)}; expected a number or null')
    try:
        return float(v)
    except (ValueError, OverflowError):
        return math.nan


def _buffer(buffers: dict[str, Any], name: str) -> tuple[list[float], bool]:
    """Return one buffer's values and whether it came in full."""
    entry = buffers.get(name)
    if entry is None:
        raise PhyphoxError(f'/get: buffer {name!r} missing from the answer (the experiment '
                           'changed?)')
    if not isinstance(entry, dict) or not isinstance(entry.get('buffer'), list):
        raise PhyphoxError(f'/get: buffer.{name}: {show(entry)}; expected an object with a '
                           '"buffer" list')
    mode = entry.get('updateMode', 'partial')
    where = f'/get: buffer.{name}.buffer'
    return [_value(f'{where}[{i}]', v) for i, v in enumerate(entry['buffer'])], mode == 'full'


def _sensor_answer(buffers: dict[str, Any], names: SensorBuffers) -> SensorAnswer:
    """Align one sensor's four buffers on their common prefix."""
    columns = [_buffer(buffers, name) for name in names.names]
    lengths = [len(values) for values, _ in columns]
    n = min(lengths)
    t, x, y, z = (values for values, _ in columns)
    rows = list(zip(t[:n], x[:n], y[:n], z[:n]))
    return SensorAnswer(rows, any(full for _, full in columns), sum(lengths) - 4 * n)


def parse_status(doc: Any) -> Status:
    """
    Return the ``status`` of a ``/get`` answer.

    :raises PhyphoxError: no status, or ``measuring`` not a boolean.
    """
    status = doc.get('status') if isinstance(doc, dict) else None
    if not isinstance(status, dict):
        raise PhyphoxError(f'/get: status: {show(status)}; expected an object with '
                           '"measuring"')
    measuring = status.get('measuring')
    if not isinstance(measuring, bool):
        raise PhyphoxError(f'/get: status.measuring: {show(measuring)}; expected true or '
                           'false')
    session = status.get('session', '')
    if isinstance(session, bool) or not isinstance(session, (str, int)):
        raise PhyphoxError(f'/get: status.session: {show(session)}; expected a string')
    return Status(str(session), measuring)


def parse_get(doc: Any, accel: SensorBuffers, gyro: SensorBuffers) -> GetAnswer:
    """
    Parse a ``/get`` answer into both sensors' aligned rows and the status.

    :param doc: the decoded JSON.
    :param accel: the accelerometer's buffers.
    :param gyro: the gyroscope's buffers.
    :raises PhyphoxError: not the schema, or a buffer missing.
    """
    if not isinstance(doc, dict):
        raise PhyphoxError(f'/get: {show(doc)}; expected an object with "buffer" and '
                           '"status"')
    status = parse_status(doc)
    buffers = doc.get('buffer')
    if not isinstance(buffers, dict):
        raise PhyphoxError(f'/get: buffer: {show(buffers)}; expected an object of buffers')
    return GetAnswer(status, _sensor_answer(buffers, accel), _sensor_answer(buffers, gyro))


@dataclass(frozen=True)
class NewRows:
    """
    The rows of an answer not received before, finite, in increasing time.

    :param rows: ``(t, x, y, z)``, t > the threshold and increasing, all finite.
    :param last_t: the new threshold: the greatest finite t looked at, s (None: no change).
    :param nonfinite: rows dropped for a non-finite (or null) t, x, y or z.
    :param repeated: rows dropped for a t not after the threshold or the row before.
    """

    rows: list[Row]
    last_t: float | None
    nonfinite: int
    repeated: int


def new_rows(rows: Iterable[Row], threshold: float | None) -> NewRows:
    """
    Keep the rows after ``threshold`` that are finite and in increasing time.

    :param rows: one sensor's aligned rows, in buffer order.
    :param threshold: the greatest experiment time received so far, s, or None.
    """
    out: list[Row] = []
    last = threshold
    nonfinite = repeated = 0
    for row in rows:
        t = row[0]
        if not math.isfinite(t):
            nonfinite += 1
            continue
        if last is not None and t <= last:
            repeated += 1
            continue
        last = t
        if math.isfinite(row[1]) and math.isfinite(row[2]) and math.isfinite(row[3]):
            out.append(row)
        else:
            nonfinite += 1
    return NewRows(out, last if last != threshold else None, nonfinite, repeated)


def went_backwards(answer: GetAnswer, asked: tuple[float | None, ...]) -> bool:
    """
    Whether an answer's rows start again at or before the times asked after: a clear.

    :param answer: the ``/get`` answer (in full, asked in part).
    :param asked: per sensor (accelerometer, gyroscope), the experiment time asked after, s,
        or None for a request in full.
    :returns: True if a sensor asked after a time has no rows, or its first row is not after
        that time (less the app's nudge, :func:`app_nudge`).
    """
    return any(
        t is not None and (not s.rows or not s.rows[0][0] > t - app_nudge(t))
        for t, s in zip(asked, (answer.accel, answer.gyro)))


# -- /time --------------------------------------------------------------------------------


@dataclass(frozen=True)
class TimeEvent:
    """
    One time-reference event of ``/time``.

    :param event: ``'START'`` or ``'PAUSE'`` (others are kept and ignored).
    :param experiment_time: the experiment time at the event, s.
    :param system_time: the phone's clock at the event, UTC epoch s.
    """

    event: str
    experiment_time: float
    system_time: float


def parse_time(doc: Any) -> list[TimeEvent]:
    """
    Parse a ``/time`` answer.

    :raises PhyphoxError: not a list of events with finite numbers.
    """
    if not isinstance(doc, list):
        raise PhyphoxError(f'/time: {show(doc)}; expected a list of events')
    out = []
    for i, entry in enumerate(doc):
        if not isinstance(entry, dict) or not isinstance(entry.get('event'), str):
            raise PhyphoxError(f'/time[{i}]: {show(entry)}; expected an object with "event", '
                               '"experimentTime" and "systemTime"')
        times = []
        for key in ('experimentTime', 'systemTime'):
            v = entry.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PhyphoxError(f'/time[{i}].{key}: {show(v)}; expected a number (s)')
            times.append(float(v))
        out.append(TimeEvent(entry['event'].upper(), times[0], times[1]))
    return out
