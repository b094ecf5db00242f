"""
A stand-in for phyphox's remote access (aiohttp.web), for tests: /config, /get, /time, /control.

It answers as the apps do (phyphox-android ``RemoteServer.java``, phyphox-ios
``ExperimentWebServer.swift``; see docs/phyphox_protocol.md): ``/config``
built from an experiment file the way the app builds it (by default
``config/imu_planar_odom.phyphox``, so its buffer names), ``/get`` with ``threshold|reference``
(the app's threshold nudge included), ``full`` and single values, the session id and the
forced full update after a clear, ``/time`` events, ``/control?cmd=start|stop|clear``.

Its data is a recording: ``(N, 4)`` arrays ``t, x, y, z`` per sensor (t in s of experiment
time), from numpy or from a phyphox export folder (``Accelerometer.csv``, ``Gyroscope.csv``;
cells parsed with :func:`float` on their text, so the values are the float64 the project's
reader gets; read at test time, never copied). A sample becomes visible once the experiment
time passes its t: experiment time runs with the monotonic clock (times ``speed``, for fast
tests of the client logic) while measuring, stands still while paused. The phone's clock
(``systemTime`` of the events) starts at ``start_system_time`` (UTC epoch s, as given to
``csv2bag --start-time``) at the first start and runs on, ``speed`` times the monotonic clock.

Faults on demand: ``/time`` answered 404 (an old app), pause and resume, clear (the app's
"clear data": measurement stopped, buffers empty, time reference reset, next ``/get`` in full,
the session id kept) and a new session (the experiment reopened), outages (connections
refused, dropped, or HTTP 500) and one garbage answer. Values go out through
:func:`json.dumps` (its repr round-trips the float64; non-finite values as null).

Use ``with standin.running() as url:`` from a sync test: it serves on 127.0.0.1, an
ephemeral port, in a thread with its own asyncio loop.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator, Sequence
import contextlib
import csv
import json
import math
from pathlib import Path
import threading
import time
from typing import Any
from xml.etree import ElementTree
import zlib

from aiohttp import web
import numpy as np

#: The experiment file of the project, whose buffer names the stand-in uses by default.
EXPERIMENT = Path(__file__).resolve().parents[1] / 'config' / 'imu_planar_odom.phyphox'

#: Outage modes: listener closed (and open connections cut), connections cut, HTTP 500.
OUTAGES = ('refuse', 'drop', '500')

#: Garbage kinds: a body that is no JSON, JSON of another schema.
GARBAGE = ('text', 'schema')


def config_from_experiment(path: Path = EXPERIMENT) -> dict[str, Any]:
    """
    Return the ``/config`` answer the app builds from a phyphox experiment file.

    crc32 of the file's bytes (hex, lower case), title and category, the data containers
    (name, size), the sensor inputs (source: the sensor type; outputs: one-key objects in the
    order x, y, z, abs, t, accuracy, as the apps list them) and the export sets.
    """
    data = path.read_bytes()
    root = ElementTree.fromstring(data)
    title = (root.findtext('title') or '').strip()
    category = (root.findtext('category') or '').strip()
    buffers = [{'name': (c.text or '').strip(), 'size': int(c.get('size', '1'))}
               for c in root.iterfind('data-containers/container')]
    inputs = []
    for sensor in root.iterfind('input/sensor'):
        by_component = {o.get('component', ''): (o.text or '').strip()
                        for o in sensor.iterfind('output')}
        outputs = [{c: by_component[c]} for c in ('x', 'y', 'z', 'abs', 't', 'accuracy')
                   if c in by_component]
        inputs.append({'source': sensor.get('type', ''), 'outputs': outputs})
    export = [{'set': s.get('name', ''),
               'sources': [{'label': d.get('name', ''), 'buffer': (d.text or '').strip()}
                           for d in s.iterfind('data')]}
              for s in root.iterfind('export/set')]
    return {'crc32': format(zlib.crc32(data), 'x'), 'title': title, 'localTitle': title,
            'category': category, 'localCategory': category, 'buffers': buffers,
            'inputs': inputs, 'export': export}


def sensor_names(config: dict[str, Any], sources: Sequence[str]) -> tuple[str, str, str, str]:
    """Return the (t, x, y, z) buffers of the first input of one of ``sources``."""
    for entry in config['inputs']:
        if entry['source'] in sources:
            found = {k: v for out in entry['outputs'] for k, v in out.items()}
            return (found['t'], found['x'], found['y'], found['z'])
    raise ValueError(f'no input of {sources} in the config')


def read_export_csv(path: Path) -> np.ndarray:
    """
    Return a phyphox export CSV (``"Time (s)","X (m/s^2)",...``) as ``(N, 4)`` float64.

    Every cell goes through :func:`float` on its text, the value the project's reader gets.
    """
    with path.open(newline='', encoding='utf-8') as f:
        rows = list(csv.reader(f))
    header, body = rows[0], [r for r in rows[1:] if r]
    if len(header) < 4 or header[0] != 'Time (s)':
        raise ValueError(f'{path}: header {header}: expected "Time (s)" and x, y, z')
    return np.array([[float(cell) for cell in r[:4]] for r in body], dtype=np.float64)


class PhyphoxStandin:
    """
    The app's remote access over a recording; see the module docstring.

    :param accel: accelerometer ``(N, 4)``: t (s), x, y, z (m/s² with g), t increasing.
    :param gyro: gyroscope ``(M, 4)``: t (s), x, y, z (rad/s).
    :param start_system_time: the phone's clock at the first start, UTC epoch s.
    :param speed: experiment (and phone) seconds per monotonic second.
    :param time_endpoint: answer ``/time``; False: 404, as an old app does.
    :param nudge: raise thresholds as current apps do (``10**floor(log10(|thr| / 1e7))``).
    :param config: the ``/config`` answer; default :func:`config_from_experiment`.
    :param session: the session id (Android style: 6 hex digits).
    :param autostart: start measuring as soon as :meth:`running` serves.
    """

    def __init__(self, accel: np.ndarray, gyro: np.ndarray, *, start_system_time: float,
                 speed: float = 1.0, time_endpoint: bool = True, nudge: bool = True,
                 config: dict[str, Any] | None = None, session: str = '3fa9c1',
                 autostart: bool = True) -> None:
        self.accel = np.asarray(accel, dtype=np.float64)
        self.gyro = np.asarray(gyro, dtype=np.float64)
        self.start_system_time = float(start_system_time)
        self.speed = float(speed)
        self.time_endpoint = time_endpoint
        self.nudge = nudge
        self.config = config_from_experiment() if config is None else config
        self.accel_names = sensor_names(self.config, ('accelerometer', 'linear_acceleration'))
        self.gyro_names = sensor_names(self.config, ('gyroscope',))
        self.session = session
        self.autostart = autostart
        self._lock = threading.Lock()
        self.events: list[dict[str, Any]] = []
        self.measuring = False
        self._exp_base = 0.0          # experiment time at the last start, or while stopped
        self._mono_base = 0.0         # monotonic time at the last start
        self._mono_first: float | None = None
        self._empty = True            # cleared (or never started): the buffers are empty
        self._force_full = False
        self._outage: str | None = None
        self._outage_until: float | None = None
        self._garbage: str | None = None
        self.requests: list[str] = []
        self.gets = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._site: web.TCPSite | None = None
        self.port: int | None = None

    @classmethod
    def from_export(cls, folder: Path, **kwargs: Any) -> PhyphoxStandin:
        """Build from a phyphox export folder's ``Accelerometer.csv`` and ``Gyroscope.csv``."""
        return cls(read_export_csv(folder / 'Accelerometer.csv'),
                   read_export_csv(folder / 'Gyroscope.csv'), **kwargs)

    # -- clocks (under the lock) -----------------------------------------------------------

    def _system_time(self, mono: float) -> float:
        """Return the phone's clock at monotonic ``mono``, UTC epoch s."""
        first = mono if self._mono_first is None else self._mono_first
        return self.start_system_time + self.speed * (mono - first)

    def _experiment_time(self, mono: float) -> float:
        """Return the experiment time at monotonic ``mono``, s."""
        if not self.measuring:
            return self._exp_base
        return self._exp_base + self.speed * (mono - self._mono_base)

    def experiment_time(self) -> float:
        """Return the experiment time now, s."""
        with self._lock:
            return self._experiment_time(time.monotonic())

    def system_time(self) -> float:
        """Return the phone's clock now, UTC epoch s."""
        with self._lock:
            return self._system_time(time.monotonic())

    def _visible(self, data: np.ndarray, mono: float) -> np.ndarray:
        """Return the rows of ``data`` the app holds at ``mono``."""
        if self._empty:
            return data[:0]
        n = int(np.searchsorted(data[:, 0], self._experiment_time(mono), side='right'))
        return data[:n]

    # -- the app's controls ----------------------------------------------------------------

    def start(self) -> None:
        """Press play: a START event; experiment time runs on from where it stood."""
        with self._lock:
            self._start(time.monotonic())

    def _start(self, mono: float) -> None:
        if self.measuring:
            return
        if self._mono_first is None:
            self._mono_first = mono
        self.events.append({'event': 'START', 'experimentTime': self._exp_base,
                            'systemTime': self._system_time(mono)})
        self.measuring, self._mono_base, self._empty = True, mono, False

    def pause(self) -> None:
        """Press pause: a PAUSE event; experiment time stands still."""
        with self._lock:
            self._pause(time.monotonic())

    def _pause(self, mono: float) -> None:
        if not self.measuring:
            return
        self._exp_base = self._experiment_time(mono)
        self.measuring = False
        self.events.append({'event': 'PAUSE', 'experimentTime': self._exp_base,
                            'systemTime': self._system_time(mono)})

    def clear(self, start: bool = False) -> None:
        """
        Clear the data as the app does: stop, empty the buffers, reset the time reference.

        The next ``/get`` answers every buffer in full; the session id is kept. The recording
        plays again from t = 0 at the next start (``start=True``: at once).
        """
        with self._lock:
            self._clear(time.monotonic(), start)

    def _clear(self, mono: float, start: bool) -> None:
        self._pause(mono)
        self.events = []
        self._exp_base, self._empty, self._force_full = 0.0, True, True
        if start:
            self._start(mono)

    def new_session(self, session: str = '7b20e4', start: bool = True) -> None:
        """Reopen the experiment: a new session id, empty buffers, time from 0 again."""
        with self._lock:
            self._clear(time.monotonic(), start)
            self.session, self._force_full = session, False

    def outage(self, mode: str = 'refuse', duration: float | None = None) -> None:
        """
        Fail every request from now on (the app in the background, Wi-Fi gone).

        :param mode: ``'refuse'`` (listener closed, open connections cut), ``'drop'``
            (connections cut without an answer) or ``'500'`` (HTTP 500).
        :param duration: end it after this many monotonic seconds (None: :meth:`end_outage`).
        """
        if mode not in OUTAGES:
            raise ValueError(f'outage mode {mode!r}: expected one of {OUTAGES}')
        with self._lock:
            self._outage = mode
            self._outage_until = None if duration is None else time.monotonic() + duration
        if mode == 'refuse':
            self._call(self._stop_site())

    def end_outage(self) -> None:
        """Answer again (the measurement ran on meanwhile: nothing was lost)."""
        with self._lock:
            mode, self._outage, self._outage_until = self._outage, None, None
        if mode == 'refuse':
            self._call(self._start_site())

    def garbage_once(self, kind: str = 'text') -> None:
        """Answer the next ``/get`` with garbage: ``'text'`` (no JSON) or ``'schema'``."""
        if kind not in GARBAGE:
            raise ValueError(f'garbage kind {kind!r}: expected one of {GARBAGE}')
        with self._lock:
            self._garbage = kind

    # -- HTTP ------------------------------------------------------------------------------

    def _failing(self) -> str | None:
        """Return the outage mode in force (ending a timed one), under the lock."""
        if self._outage_until is not None and time.monotonic() >= self._outage_until:
            self._outage, self._outage_until = None, None
        return self._outage

    async def _fail(self, request: web.Request, mode: str) -> web.StreamResponse:
        """Answer a request during an outage."""
        if mode == '500':
            return web.json_response({'error': 'Internal error.'}, status=500)
        if request.transport is not None:
            request.transport.close()
        return web.Response(status=500)

    @web.middleware
    async def _middleware(self, request: web.Request, handler: Any) -> web.StreamResponse:
        """Log the raw request; apply outages."""
        with self._lock:
            self.requests.append(request.raw_path)
            mode = self._failing()
        if mode is not None:
            return await self._fail(request, mode)
        return await handler(request)

    async def _config(self, request: web.Request) -> web.StreamResponse:
        """``/config``."""
        return web.json_response(self.config)

    async def _time(self, request: web.Request) -> web.StreamResponse:
        """``/time``: the events, or 404 like an old app."""
        if not self.time_endpoint:
            raise web.HTTPNotFound()
        with self._lock:
            return web.json_response(list(self.events))

    async def _control(self, request: web.Request) -> web.StreamResponse:
        """``/control?cmd=start|stop|clear``."""
        cmd = request.query.get('cmd')
        actions = {'start': self.start, 'stop': self.pause, 'clear': self.clear}
        if cmd not in actions:
            return web.json_response({'result': False})
        actions[cmd]()
        return web.json_response({'result': True})

    def _threshold(self, text: str) -> float:
        """Return a ``/get`` threshold as the app compares it (nudged)."""
        thr = float(text)
        if self.nudge and math.isfinite(thr) and thr != 0.0:
            thr += 10.0 ** math.floor(math.log10(abs(thr) / 1e7))
        return thr

    async def _get(self, request: web.Request) -> web.StreamResponse:
        """``/get``: buffers as the app answers them, from one snapshot."""
        with self._lock:
            self.gets += 1
            garbage, self._garbage = self._garbage, None
            mono = time.monotonic()
            acc, gyr = self._visible(self.accel, mono), self._visible(self.gyro, mono)
            force_full, self._force_full = self._force_full, False
            status = {'session': self.session, 'measuring': self.measuring, 'timedRun': False,
                      'countDown': 0}
        if garbage == 'text':
            return web.Response(text='<html><body>phyphox is busy</body></html>',
                                content_type='text/html')
        if garbage == 'schema':
            return web.json_response({'buffer': [], 'status': 'measuring'})
        columns: dict[str, np.ndarray] = {}
        for names, data in ((self.accel_names, acc), (self.gyro_names, gyr)):
            for k, name in enumerate(names):
                columns[name] = data[:, k]
        out: dict[str, Any] = {}
        for name, value in request.query.items():
            if name in out or name not in columns:
                continue  # the app answers each name once and skips unknown buffers
            data = columns[name]
            if value == '':
                mode, values = 'single', data[-1:]
            elif value == 'full' or force_full:
                mode, values = 'full', data
            else:
                text, _, ref_name = value.partition('|')
                try:
                    thr = self._threshold(text)
                except ValueError:
                    return web.json_response({'error': 'Invalid threshold.'}, status=400)
                if ref_name and ref_name not in columns:
                    return web.json_response({'error': 'Unknown reference buffer.'},
                                             status=400)
                ref = columns[ref_name] if ref_name else data
                n = min(len(data), len(ref))
                mode, values = 'partial', data[:n][~(ref[:n] <= thr)]  # NaN is kept, as in Java
            out[name] = {'size': 0, 'updateMode': mode,
                         'buffer': [v if math.isfinite(v) else None for v in values.tolist()]}
        body = json.dumps({'buffer': out, 'status': status}, allow_nan=False)
        return web.Response(text=body, content_type='application/json')

    # -- serving ---------------------------------------------------------------------------

    async def _start_site(self) -> None:
        """Listen on 127.0.0.1 (the port of before, or an ephemeral one)."""
        assert self._runner is not None
        self._site = web.TCPSite(self._runner, '127.0.0.1', self.port or 0)
        await self._site.start()
        if self.port is None:
            server = self._site._server
            assert server is not None
            self.port = server.sockets[0].getsockname()[1]

    async def _stop_site(self) -> None:
        """Stop listening."""
        if self._site is not None:
            await self._site.stop()
            self._site = None

    def _call(self, coro: Any) -> Any:
        """Run a coroutine in the server's loop from another thread; wait for it."""
        if self._loop is None:
            coro.close()
            return None
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout=10.0)

    @contextlib.contextmanager
    def running(self) -> Iterator[str]:
        """Serve in a thread of its own; yield the base URL (``http://127.0.0.1:PORT``)."""
        loop = asyncio.new_event_loop()
        ready = threading.Event()
        failed: list[BaseException] = []

        async def setup() -> None:
            app = web.Application(middlewares=[self._middleware])
            app.router.add_get('/config', self._config)
            app.router.add_get('/get', self._get)
            app.router.add_get('/time', self._time)
            app.router.add_get('/control', self._control)
            self._runner = web.AppRunner(app, handle_signals=False, access_log=None)
            await self._runner.setup()
            await self._start_site()

        def serve() -> None:
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(setup())
            except BaseException as err:  # reported to the caller
                failed.append(err)
                ready.set()
                return
            ready.set()
            loop.run_forever()
            if self._runner is not None:
                loop.run_until_complete(self._runner.cleanup())
            loop.close()

        thread = threading.Thread(target=serve, name='phyphox-standin', daemon=True)
        thread.start()
        ready.wait(timeout=10.0)
        if failed:
            raise failed[0]
        self._loop = loop
        if self.autostart:
            self.start()
        try:
            yield f'http://127.0.0.1:{self.port}'
        finally:
            self._loop = None
            loop.call_soon_threadsafe(loop.stop)
            thread.join(timeout=10.0)
