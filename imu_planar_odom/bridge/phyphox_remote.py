"""
phyphox's remote access, polled: the accelerometer (with g) and the gyroscope, UTC-stamped.

phyphox (RWTH Aachen) serves the open experiment on the phone once "Allow remote access" is
on, at the address the app shows (Android: port 8080; iOS: port 80, else 8080 and up). The
experiment must record the accelerometer *with* g and the gyroscope: no built-in one does
both, so load ``config/imu_planar_odom.phyphox`` (installed in
``share/imu_planar_odom/config``) in the app.

**Protocol**, as the apps implement it (phyphox-android ``RemoteServer.java``,
``ExperimentTimeReference.java``, ``SensorInput.java``; phyphox-ios
``ExperimentWebServer.swift``, ``ExperimentTimeReference.swift``,
``ExperimentSensorInput.swift``):

* ``GET /config``: ``{"crc32": "<hex>", "title", "localTitle", "category", "localCategory",
  "buffers": [{"name", "size"}], "inputs": [...], "export": [{"set", "sources": [{"label",
  "buffer"}]}]}``. Each input is ``{"source": <sensor type of the experiment file>,
  "outputs": [{"x": "accX"}, {"y": "accY"}, {"z": "accZ"}, {"t": "acc_time"}]}``: a list of
  one-key objects, component -> buffer name, listing only the components the experiment uses
  (also ``abs``, ``accuracy``). Sources are ``accelerometer`` (with g), ``linear_acceleration``
  (without g: the built-in "Acceleration (without g)"), ``gyroscope``, ``magnetic_field``, ...,
  and ``audio``, ``location``, ``bluetooth`` (the last without outputs). :func:`parse_config`
  takes the first ``accelerometer`` and ``gyroscope`` inputs with all of x, y, z and t.
* ``GET /get?accX=12.3|acc_time&...&acc_time=12.3``: for ``threshold|reference``, the buffer's
  values at the indices where the reference buffer holds a value above the threshold (no
  reference: the buffer's own values above it); ``full``: the whole buffer. Answer:
  ``{"buffer": {name: {"size", "updateMode": "partial" | "full", "buffer": [...]}}, "status":
  {"session", "measuring", "timedRun", "countDown"}}``; every non-finite value is ``null``.
  Current apps raise the threshold by ``10**floor(log10(|threshold| / 1e7))`` before comparing
  (Android writes numbers with 8 significant digits, so a value sent back would otherwise come
  again): :func:`request_threshold` takes that off again, lest samples be lost, and
  :func:`new_rows` drops what therefore comes twice. The query is sent with the literal ``|``
  (``accX=12.3|acc_time``), names percent-encoded; both apps percent-decode the query first, so
  ``%7C`` is read the same. A buffer name the experiment lacks is skipped; an unknown reference
  buffer is answered 400.
* All buffers of one answer are copied under the experiment's data lock, and a sensor appends
  x, y, z and t under that lock, so they come in equal lengths. Should they not, the common
  prefix is taken: the threshold becomes the time of its last sample, so the rest comes with
  the next poll (and is counted in ``unpaired`` meanwhile).
* ``status.session``: made when the app's remote server starts (Android: 6 hex digits, kept
  while the experiment stays open; iOS: a decimal number, new at each start of the server). It
  does **not** change on "clear data": the app then stops the measurement, empties every
  buffer, resets its time reference and answers the next ``/get`` (of any client) with every
  buffer in full (``updateMode: full``).
* ``GET /time`` (apps since about 2021): ``[{"event": "START" | "PAUSE", "experimentTime": s,
  "systemTime": UTC epoch s}, ...]``; the first START at experiment time 0, a PAUSE at each
  stop and a START with the same experiment time at each resume: experiment time stands still
  while paused. Empty before the first start and after a clear. Older apps answer 404.
* ``GET /control?cmd=start|stop|clear`` exists; this client never sends it.
* Axes and units: Android passes the sensor values on; iOS multiplies CoreMotion's g by
  ``kG = -9.81``, so both read +9.81 m/s² on z face-up (the ROS/Android convention), as in the
  CSV export, which :mod:`imu_planar_odom.io.phone_csv.phyphox` reads without a flip; the same
  is done here. Gyroscope: rad/s.

**Stamps.** A sample at experiment time ``t`` (s) is stamped with the latest START event whose
experiment time is <= ``t``: ``round(systemTime·1e9) − round(experimentTime·1e9) +
round(t·1e9)`` ns, the arithmetic of the CSV reader, so a recording without pauses gets the
same stamps bit for bit as ``csv2bag --start-time <first START>`` gives its export. (The reader
anchors every sample at the first START; after a pause these stamps follow the phone's clock
instead.) Samples past a PAUSE whose resume is not yet known make ``/time`` be read again. An
app without ``/time`` (404) gets the arrival time instead: the newest sample of the first poll
that brings samples is stamped with that poll's arrival time (``now_ns``), the others by their
experiment times from it; again after each resume. (The newest rather than the first sample:
connected to a measurement that has run for a while, the first sample is that old, and a
fresh measurement's first sample would be stamped up to a poll period in the future.) That is
said in the log; those stamps carry the network latency. Precision: iOS sends the doubles
in full; Android writes 8 significant digits (``0.#######E0``), so its live times, and the
stamps, are rounded to 1 µs below 100 s, 10 µs to 1000 s, 1 ms beyond 10000 s, while its CSV
export has 10 digits.

**Samples** are ``(stamp_ns, x, y, z)``: UTC epoch ns; m/s² (accelerometer, with g) or rad/s,
phone frame. A sample with a null or non-finite t, x, y or z is dropped and counted
(``nonfinite``), as is one whose stamp is not after the previous one of its sensor
(``repeated``, with the repeats of the threshold take-back).

**Polling** (:class:`PhyphoxPoller`): ``/config`` at start, ``/time``, then ``/get`` every
``poll_period``, asking each sensor for the values after the last time received (``full``
before the first: connected to a long measurement, the first answer holds all of it, which
``timeout`` must allow). Each answer with new samples goes to the sink at once. The poller
keeps going through

* a pause (``measuring: false``): no data; logged once; ``/time`` is read again on resume;
* connection errors, timeouts and HTTP 5xx (app in the background, Wi-Fi gone): one warning
  per outage, retries with a backoff doubling from ``poll_period`` up to ``max_backoff``, one
  line when it is back; then ``/config`` is read again (a crc32 or buffer change is a restart)
  and ``/time`` too. What the app buffered meanwhile arrives with the next answer;
* bad answers (not JSON, not the schema, HTTP 4xx): counted and logged, then retried.

**Restarts**: ``sink.restart(reason)``, the thresholds start over and ``/time`` is read again
when the measurement is another one:

* the session id changed and so did the experiment or the time reference (first START); a
  new id over the same experiment and the same first START is the same measurement behind a
  restarted server (iOS makes a new id at each start of its server) and goes on;
* the experiment changed (crc32 or buffers of ``/config``, read again after an outage);
* the measurement was cleared: an answer in full to a request in part, with a reset time
  reference (another first START, or none) or, without ``/time``, experiment time gone
  backwards; or a reset time reference seen by a later ``/time`` (read on each resume and
  every ``time_check_period`` while measuring, in case another client took the full answer).

The rows of an answer that came with a restart are dropped, except those of the full answer
after a clear, which holds the new measurement from its start.
"""

from __future__ import annotations

import asyncio
from bisect import bisect_right
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
import logging
import math
from typing import Any, Protocol
from urllib.parse import quote

import aiohttp
from imu_planar_odom.bridge.json_text import load, show
import yarl

#: One sample: (stamp, UTC epoch ns; x, y, z in m/s² or rad/s, phone frame).
Sample = tuple[int, float, float, float]

#: One aligned row of an answer: (t, experiment time s; x, y, z), possibly non-finite.
Row = tuple[float, float, float, float]

#: ``log(level, message)``, level ``'debug'``, ``'info'``, ``'warn'`` or ``'error'``.
Log = Callable[[str, str], None]

#: The ``/config`` sources read: acceleration with g (m/s²) and angular rate (rad/s).
ACCEL_SOURCE = 'accelerometer'
GYRO_SOURCE = 'gyroscope'

#: The experiment file that records both, relative to the package's share directory.
EXPERIMENT_FILE = 'config/imu_planar_odom.phyphox'

#: Components a sensor input must map to buffers.
COMPONENTS = ('t', 'x', 'y', 'z')

#: Characters of an offending value or body shown in a :class:`PhyphoxError` message.
SHOW_MAX = 80

_LOGGER = logging.getLogger(__name__)
_LEVELS = {'debug': logging.DEBUG, 'info': logging.INFO, 'warn': logging.WARNING,
           'error': logging.ERROR}


def _log_to_logging(level: str, message: str) -> None:
    """Log through :mod:`logging` (the default ``log`` of :class:`PhyphoxPoller`)."""
    _LOGGER.log(_LEVELS.get(level, logging.INFO), message)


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
    The buffers one sensor input of the experiment writes.

    :param source: the input's source (``'accelerometer'``, ``'gyroscope'``).
    :param t: buffer of the experiment time, s.
    :param x: buffer of x (m/s² or rad/s, phone frame).
    :param y: buffer of y.
    :param z: buffer of z.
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
    :param sources: the sources of all inputs, in order.
    """

    crc32: str
    title: str
    accel: SensorBuffers
    gyro: SensorBuffers
    sources: tuple[str, ...]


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
    return PhyphoxConfig(crc, title, chosen[ACCEL_SOURCE], chosen[GYRO_SOURCE], sources)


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
    Return the threshold to send for the values after ``last_t``: the app's nudge taken off.

    The app then sends the values after about ``last_t`` (never after more: its nudge of the
    smaller number is at most as large), and at worst some already received again, which
    :func:`new_rows` drops.

    :param last_t: the greatest experiment time received, s.
    """
    return last_t - app_nudge(last_t)


def get_query(accel: SensorBuffers, gyro: SensorBuffers,
              thresholds: tuple[float | None, float | None]) -> str:
    """
    Return the query of a ``/get`` for both sensors (no leading ``?``).

    ``accX=<thr>|acc_time&accY=...&accZ=...&acc_time=<thr>`` per sensor, with the literal
    ``|`` and the names percent-encoded; a threshold of None asks for the whole buffers
    (``full``). Thresholds are written with :func:`repr` (they are >= 0 and < 1e16 s, so the
    text has no ``+``, which the apps would read as a space).

    :param accel: the accelerometer's buffers.
    :param gyro: the gyroscope's buffers.
    :param thresholds: per sensor, the greatest experiment time received (s), or None.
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


def start_anchor_ns(event: TimeEvent) -> int:
    """
    Return the UTC epoch ns of experiment time 0 by one START event.

    ``int(round(systemTime·1e9)) − int(round(experimentTime·1e9))``, as the CSV reader
    anchors ``meta/time.csv``.
    """
    return int(round(event.system_time * 1e9)) - int(round(event.experiment_time * 1e9))


def experiment_to_utc_ns(events: Sequence[TimeEvent], t: float) -> int | None:
    """
    Map experiment time to UTC epoch ns by the latest START event at or before it.

    ``start_anchor_ns(start) + round(t·1e9)``, the CSV reader's arithmetic (a time before the
    first START takes the first).

    :param events: the ``/time`` events, in order.
    :param t: experiment time, s.
    :returns: UTC epoch ns, or None without a START event.
    """
    anchor = TimeBase(events).anchor_ns(t)
    return None if anchor is None else anchor + int(round(t * 1e9))


class TimeBase:
    """
    Experiment time to UTC epoch ns: segments ``(from experiment time, anchor ns)``.

    From ``/time``: one segment per START event. Without it (:meth:`add_arrival_anchor`): one
    per (re)start, anchored at an arrival time.

    :param events: the ``/time`` events, or None for an app without ``/time``.
    """

    def __init__(self, events: Sequence[TimeEvent] | None) -> None:
        self.events = None if events is None else list(events)
        self._from: list[float] = []
        self._anchor: list[int] = []
        self._paused_at: float | None = None
        for e in self.events or []:
            if e.event == 'START':
                self._from.append(e.experiment_time)
                self._anchor.append(start_anchor_ns(e))
                self._paused_at = None
            elif e.event == 'PAUSE' and self._from:
                self._paused_at = e.experiment_time

    @property
    def from_arrival(self) -> bool:
        """Whether the app has no ``/time`` and arrival times anchor the stamps."""
        return self.events is None

    @property
    def first_start(self) -> TimeEvent | None:
        """Return the first START event (it identifies a measurement), or None."""
        return next((e for e in self.events or [] if e.event == 'START'), None)

    def add_arrival_anchor(self, t_from: float, t_newest: float, arrival_ns: int) -> int:
        """
        Anchor the times from ``t_from`` on so that ``t_newest`` maps to ``arrival_ns``.

        :returns: the anchor, UTC epoch ns of experiment time 0.
        """
        anchor = int(arrival_ns) - int(round(t_newest * 1e9))
        self._from.append(t_from)
        self._anchor.append(anchor)
        return anchor

    def covers(self, t: float) -> bool:
        """Whether ``t`` has a START at or before it and is not past a PAUSE after that."""
        return bool(self._from) and (self._paused_at is None or t <= self._paused_at)

    def anchor_ns(self, t: float) -> int | None:
        """Return the anchor of the latest segment starting at or before ``t`` (or the first)."""
        if not self._from:
            return None
        return self._anchor[max(bisect_right(self._from, t) - 1, 0)]

    def stamp_ns(self, t: float) -> int:
        """
        Return the UTC epoch ns of experiment time ``t``.

        :raises RuntimeError: no segment yet.
        """
        anchor = self.anchor_ns(t)
        if anchor is None:
            raise RuntimeError('no time reference yet')
        return anchor + int(round(t * 1e9))


# -- the poller ---------------------------------------------------------------------------


class PhyphoxSink(Protocol):
    """What :class:`PhyphoxPoller` hands the samples to."""

    def add(self, accel: Sequence[Sample], gyro: Sequence[Sample], arrival_ns: int) -> object:
        """
        Take the new samples of one answer (at least one), each sensor in stamp order.

        :param accel: accelerometer, ``(UTC epoch ns, x, y, z)``, m/s² with g, phone frame.
        :param gyro: gyroscope, ``(UTC epoch ns, x, y, z)``, rad/s, phone frame.
        :param arrival_ns: ``now_ns()`` when the answer arrived, ns.
        """

    def restart(self, reason: str) -> object:
        """Forget the session: the measurement was cleared or restarted (``reason`` says)."""


class _Unreachable(Exception):
    """A request that failed on the way: connection, timeout, or HTTP 5xx."""


class _ConfigRetry(Exception):
    """``/config`` names an experiment without the sensors: logged already; retried."""


def _same_experiment(a: PhyphoxConfig, b: PhyphoxConfig) -> bool:
    """Whether two ``/config`` answers name the same experiment and buffers."""
    return (a.crc32, a.accel, a.gyro) == (b.crc32, b.accel, b.gyro)


#: Bad ``/time`` answers in a row after which the poller goes on without it.
TIME_FAILURES_MAX = 5

#: The counters of :meth:`PhyphoxPoller.counts`.
COUNTERS = ('requests', 'polls', 'errors', 'outages', 'bad_answers', 'config_errors',
            'config_reads', 'time_reads', 'samples_accel', 'samples_gyro', 'nonfinite',
            'repeated', 'unpaired', 'restarts')


class PhyphoxPoller:
    """
    Poll phyphox's remote access into a sink until cancelled; see the module docstring.

    :param url: the address the app shows, e.g. ``http://192.168.1.20:8080``.
    :param sink: takes the samples and the restarts.
    :param now_ns: the receiving clock, ns (the arrival time of each answer).
    :param poll_period: period of the ``/get`` requests, s.
    :param timeout: limit of each request, s.
    :param log: ``log(level, message)``, level ``'debug'``, ``'info'``, ``'warn'`` or
        ``'error'``.
    :param max_backoff: longest wait between retries after failures, s.
    :param time_check_period: how often ``/time`` is read again while measuring, s.
    :raises ValueError: a URL that is not http(s)://host[:port], or a period out of range.
    """

    def __init__(self, url: str, sink: PhyphoxSink, now_ns: Callable[[], int], *,
                 poll_period: float = 0.1, timeout: float = 5.0, log: Log = _log_to_logging,
                 max_backoff: float = 2.0, time_check_period: float = 2.0) -> None:
        parsed = yarl.URL(url.strip())
        if parsed.scheme not in ('http', 'https') or not parsed.host:
            raise ValueError(f'phyphox URL {url!r}: expected http://HOST:PORT as the app shows '
                             'it')
        for name, value in (('poll_period', poll_period), ('timeout', timeout),
                            ('max_backoff', max_backoff),
                            ('time_check_period', time_check_period)):
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0 s, got {value}')
        self.url = str(parsed.with_query(None).with_fragment(None)).rstrip('/')
        self.sink = sink
        self.poll_period = float(poll_period)
        self.timeout = float(timeout)
        self.max_backoff = max(float(max_backoff), self.poll_period)
        self.time_check_period = float(time_check_period)
        self._now_ns = now_ns
        self._log = log
        self._counts = dict.fromkeys(COUNTERS, 0)
        self._http: aiohttp.ClientSession | None = None
        self.config: PhyphoxConfig | None = None
        self._config_due = True
        self.session: str | None = None
        self.timebase: TimeBase | None = None
        self._time_due = True
        self._next_time_check = 0.0
        self._thresholds: list[float | None] = [None, None]
        self._last_stamp: list[int | None] = [None, None]
        self.measuring: bool | None = None
        self._seen_running = False
        self._reanchor = True
        self._failures = 0
        self._outage_since: float | None = None
        self._outage_failures = 0
        self._last_problem: str | None = None
        self._warned_uncovered = False
        self._time_failures = 0

    # -- public ---------------------------------------------------------------------------

    def counts(self) -> dict[str, int]:
        """Return every counter by name (requests, answers, samples, drops, restarts)."""
        return dict(self._counts)

    def describe(self) -> str:
        """Return one log line: what is polled and the counters."""
        c = self._counts
        title = repr(self.config.title) if self.config is not None else 'no experiment yet'
        stamps = ('no time reference yet' if self.timebase is None else
                  'arrival-time stamps (no /time)' if self.timebase.from_arrival else
                  'phone stamps (/time)')
        return (f'phyphox {self.url}: {title}, {stamps}; {c["polls"]} answers, '
                f'{c["samples_accel"]} accel + {c["samples_gyro"]} gyro samples, '
                f'{c["nonfinite"]} non-finite, {c["errors"]} failed requests '
                f'({c["outages"]} outages), {c["bad_answers"]} bad answers, '
                f'{c["restarts"]} restarts')

    async def run(self) -> None:
        """Poll until cancelled, with one HTTP session; never returns otherwise."""
        loop = asyncio.get_running_loop()
        timeout = aiohttp.ClientTimeout(total=self.timeout)
        async with aiohttp.ClientSession(timeout=timeout) as http:
            self._http = http
            try:
                due = loop.time()
                while True:
                    ok = await self._step()
                    now = loop.time()
                    if ok:
                        due = max(due + self.poll_period, now)
                    else:
                        wait = self.poll_period * 2.0 ** min(self._failures, 16)
                        due = now + min(wait, self.max_backoff)
                    await asyncio.sleep(max(due - now, 0.0))
            finally:
                self._http = None

    # -- one step -------------------------------------------------------------------------

    async def _step(self) -> bool:
        """Make one poll (reading /config and /time first when due); False after a failure."""
        try:
            if self._config_due or self.config is None:
                await self._load_config()
            if self._time_due or self.timebase is None:
                await self._reload_time()
            await self._poll()
        except _ConfigRetry:
            self._failures += 1  # logged already
            return False
        except _Unreachable as err:
            self._failures += 1
            self._counts['errors'] += 1
            if self._outage_since is None:
                self._outage_since = asyncio.get_running_loop().time()
                self._outage_failures = 0
                self._counts['outages'] += 1
                self._log('warn', f'phyphox at {self.url} unreachable ({err}): is the app open '
                                  'in the foreground, with remote access on, on this network? '
                                  f'Retrying every {self.max_backoff:g} s at most')
            self._outage_failures += 1
            return False
        except PhyphoxError as err:
            self._failures += 1
            self._problem('warn', f'phyphox: bad answer, ignored: {err.message}')
            return False
        self._failures = 0
        self._last_problem = None
        if self._outage_since is not None:
            down = asyncio.get_running_loop().time() - self._outage_since
            self._log('info', f'phyphox at {self.url} answers again after {down:.1f} s '
                              f'({self._outage_failures} failed requests)')
            self._outage_since = None
            self._config_due = self._time_due = True  # the app may have been restarted
        return True

    def _problem(self, level: str, message: str) -> None:
        """Count a bad answer; log it unless it repeats the last problem logged."""
        self._counts['bad_answers'] += 1
        if message != self._last_problem:
            self._log(level, message)
            self._last_problem = message

    async def _fetch(self, path_qs: str) -> tuple[int, bytes]:
        """
        GET ``path_qs`` (already encoded); return the status and the body.

        :raises _Unreachable: connection error, timeout, or HTTP 5xx.
        """
        assert self._http is not None
        self._counts['requests'] += 1
        try:
            async with self._http.get(yarl.URL(self.url + path_qs, encoded=True)) as resp:
                body = await resp.read()
                status = resp.status
        except asyncio.TimeoutError as err:
            raise _Unreachable(f'no answer within {self.timeout:g} s') from err
        except (aiohttp.ClientError, OSError) as err:
            raise _Unreachable(f'{type(err).__name__}: {err}') from err
        if status >= 500:
            raise _Unreachable(f'HTTP {status} on {path_qs.split("?")[0]}')
        return status, body

    async def _fetch_config(self) -> PhyphoxConfig:
        """
        Read and parse ``/config``.

        :raises _ConfigRetry: not the experiment needed (logged once, as an error).
        """
        status, body = await self._fetch('/config')
        self._counts['config_reads'] += 1
        if status != 200:
            raise PhyphoxError(f'/config: HTTP {status} (an app without /config? update '
                               'phyphox)')
        try:
            return parse_config(decode_json(body, '/config'))
        except PhyphoxError as err:
            self._counts['config_errors'] += 1
            if err.message != self._last_problem:
                self._log('error', f'phyphox: {err.message}')
                self._last_problem = err.message
            raise _ConfigRetry(err.message) from err

    async def _load_config(self) -> None:
        """Read ``/config``; a changed experiment (crc32 or buffers) is a restart."""
        config = await self._fetch_config()
        old, self.config, self._config_due = self.config, config, False
        if old is None:
            self._log('info', f'phyphox experiment {config.title!r} (crc32 {config.crc32 or "?"}'
                              f'): accelerometer {"/".join(config.accel.names)}, gyroscope '
                              f'{"/".join(config.gyro.names)}')
        elif not _same_experiment(old, config):
            await self._restart(f'the phyphox experiment changed to {config.title!r} (crc32 '
                                f'{old.crc32 or "?"} -> {config.crc32 or "?"})')

    async def _read_time(self) -> list[TimeEvent] | None:
        """
        Read ``/time``: its events, or None when the app has none (404).

        After :data:`TIME_FAILURES_MAX` bad answers in a row it is taken as missing (warned),
        so that a broken ``/time`` does not stop the polling.
        """
        status, body = await self._fetch('/time')
        self._counts['time_reads'] += 1
        if status == 404:
            return None
        try:
            if status != 200:
                raise PhyphoxError(f'/time: HTTP {status}')
            events = parse_time(decode_json(body, '/time'))
        except PhyphoxError as err:
            self._time_failures += 1
            if self._time_failures < TIME_FAILURES_MAX:
                raise
            self._log('warn', f'phyphox: {err.message}, {self._time_failures} times in a row: '
                              'going on without /time')
            return None
        self._time_failures = 0
        return events

    async def _reload_time(self) -> bool:
        """
        Read ``/time`` again into the time base; return True if that showed a clear.

        A clear: the first START differs from the one known, or is gone. Then the sink is
        restarted (and the time base is the new one).
        """
        events = await self._read_time()
        self._time_due = False
        self._next_time_check = asyncio.get_running_loop().time() + self.time_check_period
        old = self.timebase
        if events is None:
            if old is None or not old.from_arrival:
                self._log('info', f'phyphox at {self.url} has no /time (an older app): stamps '
                                  'are the arrival time of the newest sample of the first '
                                  'answer with samples (and again after each pause), so they '
                                  'carry the network latency; update phyphox for the '
                                  "phone's own clock")
                self.timebase = TimeBase(None)
                self._reanchor = True
            return False
        new = TimeBase(events)
        cleared = (old is not None and not old.from_arrival and old.first_start is not None
                   and new.first_start != old.first_start)
        self.timebase = new
        if cleared:
            await self._restart('the measurement was cleared in phyphox (its time reference '
                                'was reset)', reread_time=False)
        elif old is None or old.from_arrival:
            first = new.first_start
            self._log('info', 'phyphox time reference: ' + (
                f'first START at UTC {first.system_time:.3f} s' if first is not None else
                'not started yet'))
        return cleared

    async def _restart(self, reason: str, reread_time: bool = True) -> None:
        """Tell the sink, forget the thresholds and stamps, and read ``/time`` again."""
        self._counts['restarts'] += 1
        self._thresholds = [None, None]
        self._last_stamp = [None, None]
        self._reanchor = True
        self._log('info', f'phyphox: {reason}: starting over')
        self.sink.restart(reason)
        if reread_time:
            self.timebase = None
            await self._reload_time()

    async def _poll(self) -> None:
        """Make one ``/get``; hand its new samples to the sink."""
        config = self.config
        assert config is not None
        asked = tuple(self._thresholds)
        status, body = await self._fetch('/get?' + get_query(config.accel, config.gyro, asked))
        arrival_ns = int(self._now_ns())
        if status != 200:
            self._config_due = True  # an unknown reference buffer: the experiment changed?
            raise PhyphoxError(f'/get: HTTP {status}: {body[:SHOW_MAX]!r}')
        try:
            answer = parse_get(decode_json(body, '/get'), config.accel, config.gyro)
        except PhyphoxError:
            self._config_due = True
            raise
        self._counts['polls'] += 1
        if not await self._check_session(answer.status):
            return
        resumed = self._check_measuring(answer.status.measuring)
        sensors = (answer.accel, answer.gyro)
        forced = [t is not None and s.full for t, s in zip(asked, sensors)]
        if any(forced):
            if not await self._forced_full(answer, asked, all(s.full for s in sensors)):
                return
        elif resumed or (answer.status.measuring and
                         asyncio.get_running_loop().time() >= self._next_time_check):
            if await self._reload_time():
                return
        await self._take(answer, arrival_ns)

    async def _check_session(self, status: Status) -> bool:
        """
        Follow the session id; return False if the answer is to be dropped.

        A new id with the same experiment and the same time reference (first START) is the
        same measurement behind a restarted server (iOS makes a new id at each start of its
        server): it goes on. Otherwise the sink is restarted.
        """
        if self.session is None or status.session == self.session:
            self.session = status.session
            return True
        # The new id is taken only once this check is through: should a read fail, the next
        # answer makes it again.
        old = self.session
        config = await self._fetch_config()
        events = await self._read_time()
        new_base = TimeBase(events)
        tb = self.timebase
        same = (self.config is not None and _same_experiment(self.config, config)
                and tb is not None and not tb.from_arrival and tb.first_start is not None
                and new_base.first_start == tb.first_start)
        self.config, self._config_due, self.session = config, False, status.session
        if same:
            self.timebase = new_base
            self._log('info', f'phyphox session changed ({old!r} -> {status.session!r}) but '
                              'the experiment and its time reference did not: going on')
            return True
        self.timebase = new_base if events is not None else TimeBase(None)
        await self._restart(f'the phyphox session changed ({old!r} -> {status.session!r}): '
                            'the experiment was reopened or remote access restarted',
                            reread_time=False)
        return False

    def _check_measuring(self, measuring: bool) -> bool:
        """Log starts, pauses and resumes once each; return True on a (re)start seen."""
        was, self.measuring = self.measuring, measuring
        if measuring == was:
            return False
        if not measuring:
            self._log('info', 'phyphox measurement paused' if was else
                              'phyphox is not measuring: press play in the app')
            return False
        self._reanchor = True
        if was is None:
            self._seen_running = True
            return False
        self._log('info', 'phyphox measurement running again' if self._seen_running else
                          'phyphox measurement started')
        self._seen_running = True
        return True

    async def _forced_full(self, answer: GetAnswer, asked: tuple[float | None, ...],
                           all_full: bool) -> bool:
        """
        Judge an answer in full to a request in part: a clear, or not.

        :returns: whether to take the answer's rows (after a clear: with the thresholds reset).
        """
        timebase = self.timebase
        if timebase is not None and not timebase.from_arrival:
            if await self._reload_time():
                return all_full  # restarted by the reset time reference: take the new buffers
            return True  # the same measurement: new_rows drops what was received
        backwards = any(
            t is not None and (not s.rows or not s.rows[0][0] > t - app_nudge(t))
            for t, s in zip(asked, (answer.accel, answer.gyro)))
        if not backwards:
            return True
        await self._restart('the measurement was cleared in phyphox (all buffers sent again, '
                            'experiment time went backwards)')
        return all_full

    async def _take(self, answer: GetAnswer, arrival_ns: int) -> None:
        """Select the new rows, stamp them, advance the thresholds, feed the sink."""
        picked = []
        for k, sensor in enumerate((answer.accel, answer.gyro)):
            rows = new_rows(sensor.rows, self._thresholds[k])
            self._counts['nonfinite'] += rows.nonfinite
            self._counts['repeated'] += rows.repeated
            self._counts['unpaired'] += sensor.unpaired
            picked.append(rows)
        times = [row[0] for rows in picked for row in rows.rows]
        if times and not await self._stampable(times, arrival_ns):
            return
        out: list[list[Sample]] = [[], []]
        for k, rows in enumerate(picked):
            if rows.last_t is not None:
                self._thresholds[k] = rows.last_t
            if not rows.rows:
                continue
            assert self.timebase is not None  # set by _step; _stampable kept it
            stamp = self.timebase.stamp_ns
            last = self._last_stamp[k]
            for t, x, y, z in rows.rows:
                ns = stamp(t)
                if last is not None and ns <= last:
                    self._counts['repeated'] += 1
                    continue
                out[k].append((ns, x, y, z))
                last = ns
            self._last_stamp[k] = last
        if out[0] or out[1]:
            self._counts['samples_accel'] += len(out[0])
            self._counts['samples_gyro'] += len(out[1])
            self.sink.add(out[0], out[1], arrival_ns)

    async def _stampable(self, times: list[float], arrival_ns: int) -> bool:
        """
        Make sure the time base covers ``times``; False if a restart dropped the answer.

        Without ``/time`` a new arrival anchor is set after a (re)start. With it, times past a
        PAUSE (or without a START) make ``/time`` be read again; if that still does not cover
        them, the latest START is used (warned once) or, without any, the arrival time.
        """
        tb = self.timebase
        assert tb is not None
        if tb.from_arrival:
            if self._reanchor or not tb.covers(min(times)):
                anchor = tb.add_arrival_anchor(min(times), max(times), arrival_ns)
                self._reanchor = False
                self._log('info', f'phyphox stamps anchored at the arrival of experiment time '
                                  f'{max(times):.6f} s: time 0 = {anchor} ns')
            return True
        newest = max(times)
        if tb.covers(newest):
            return True
        if await self._reload_time():
            return False
        tb = self.timebase
        assert tb is not None
        if tb.covers(newest):
            return True
        if not self._warned_uncovered:
            self._warned_uncovered = True
            self._log('warn', f'phyphox /time does not cover experiment time {newest:.3f} s '
                              '(no START for it): ' + (
                                  'stamping by the latest START' if tb.first_start is not None
                                  else 'stamping by the arrival time'))
        if tb.first_start is None:
            tb.add_arrival_anchor(min(times), newest, arrival_ns)
        return True
