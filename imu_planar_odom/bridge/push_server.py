"""
The HTTP server for Sensor Logger's HTTP Push (aiohttp; no ROS here).

:class:`PushServer` checks each connection and POST in the order of :data:`REFUSALS` (a
refused one publishes nothing and is counted), takes the batches in ``messageId`` order
(:class:`~imu_planar_odom.bridge.ordering.MessageOrder`) and hands them to a
:class:`~imu_planar_odom.bridge.pipeline.BridgePipeline`. Every answer and its counter:
docs/phone_bridge.md, *Refusals: what every request gets*.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
import hmac
import json
import re
import ssl
import time
from typing import Any
import zlib

from aiohttp import web
from aiohttp.abc import AbstractAccessLogger
from imu_planar_odom.bridge.ordering import MessageOrder
from imu_planar_odom.bridge.pipeline import BridgePipeline, Log
from imu_planar_odom.bridge.sensorlogger_push import (PushDocument, PushError, PushParser,
                                                      read_document)

#: First delay after a repeated authorization failure from one address, s (then doubling).
FAIL_DELAY_S = 0.1
#: Largest such delay, s.
FAIL_DELAY_MAX_S = 5.0
#: Addresses whose failures are remembered (the oldest forgotten first).
FAIL_MEMORY = 1024
#: Period of the housekeeping tick (reorder timeouts, session timeout, idle connections), s.
TICK_S = 0.05
#: Bytes read from the socket at a time.
CHUNK = 65536

#: The refusal counters, in the order of the checks.
REFUSALS = ('too_many_connections', 'unauthorized', 'unsupported_media', 'too_large', 'timeout',
            'bad_request', 'session_conflict')

_TOKEN_QUERY = re.compile(r'(?i)([?&]token=)[^&]*')


def redact(path_qs: str) -> str:
    """Return a request path with the value of any ``token`` query parameter hidden."""
    return _TOKEN_QUERY.sub(r'\1***', path_qs)


@dataclass(frozen=True)
class PushServerConfig:
    """
    How the push server listens and what it accepts.

    The fields are the ``phone_bridge`` parameters of the same names, with their units
    (:mod:`imu_planar_odom.params.bridge`), but ``host`` (``bind_address``, checked by the
    node), ``token`` (None: any client, loopback only) and ``ssl_context`` (None: plain HTTP).
    :attr:`PushServer.port` tells which port ``port`` 0 got.
    """

    host: str = '127.0.0.1'
    port: int = 8000
    path: str = '/push'
    token: str | None = None
    max_batch_bytes: int = 1 << 20
    session_timeout: float = 5.0
    reorder_timeout: float = 0.5
    read_timeout: float = 10.0
    max_connections: int = 8
    ssl_context: ssl.SSLContext | None = None


class _Refused(Exception):
    """A request refused with ``status``, counted under ``reason``."""

    def __init__(self, status: int, reason: str, message: str) -> None:
        super().__init__(message)
        self.status, self.reason, self.message = status, reason, message


class _Guard(asyncio.Protocol):
    """
    Wrap aiohttp's protocol: refuse connections over the cap, note activity for idle cuts.

    :param inner: aiohttp's request handler, or None to refuse with 503.
    """

    def __init__(self, owner: PushServer, inner: asyncio.Protocol | None) -> None:
        self._owner, self._refuse = owner, inner is None
        self._inner = asyncio.Protocol() if inner is None else inner
        self.transport: asyncio.BaseTransport | None = None
        self.last_ns = time.monotonic_ns()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        """Accept (or refuse with 503) a new connection."""
        self.transport = transport
        if self._refuse:
            transport.write(b'HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\n'
                            b'Connection: close\r\n\r\n')
            transport.close()
            return
        self._owner._open.add(self)
        self._inner.connection_made(transport)

    def data_received(self, data: bytes) -> None:
        """Pass data on; note the activity."""
        self.last_ns = time.monotonic_ns()
        self._inner.data_received(data)

    def eof_received(self) -> bool | None:
        """Pass the end of input on."""
        return self._inner.eof_received()

    def connection_lost(self, exc: Exception | None) -> None:
        """Forget the connection."""
        self._owner._open.discard(self)
        self._inner.connection_lost(exc)

    def pause_writing(self) -> None:
        """Pass flow control on."""
        self._inner.pause_writing()

    def resume_writing(self) -> None:
        """Pass flow control on."""
        self._inner.resume_writing()


class PushServer:
    """
    Serve Sensor Logger's HTTP Push into a :class:`BridgePipeline` (docs/phone_bridge.md).

    Runs in one asyncio loop (the node's thread): :meth:`start`, then :meth:`stop`.

    :param config: how to listen and what to accept.
    :param parser: the push parser (its ``platform`` decides the signs).
    :param pipeline: clock, merge, publication.
    :param now_ns: the ROS clock, ns (the arrival time of each batch).
    :param log: ``log(level, message)``, level ``'debug'``, ``'info'`` or ``'warn'``.
    """

    def __init__(self, config: PushServerConfig, parser: PushParser, pipeline: BridgePipeline,
                 now_ns: Callable[[], int], log: Log = lambda level, message: None) -> None:
        self.config = config
        self.parser = parser
        self.pipeline = pipeline
        self._now_ns = now_ns
        self._log = log
        self.order: MessageOrder[tuple[PushDocument, int]] = MessageOrder(
            int(config.reorder_timeout * 1e9))
        self.refused = dict.fromkeys(REFUSALS, 0)
        self._counts = dict.fromkeys(('accepted', 'sessions', 'idle_closed', 'nonfinite',
                                      'unpaired'), 0)
        self.foreign: dict[str, int] = {}
        self.session_id: str | None = None
        self._last_ns = 0
        self._failures: dict[str, int] = {}
        self._open: set[_Guard] = set()
        # Transports whose request body is being read: its own read_timeout answers 408 there.
        self._reading: set[asyncio.BaseTransport] = set()
        self._runner: web.AppRunner | None = None
        self._server: asyncio.AbstractServer | None = None
        self._tick: asyncio.Task[None] | None = None
        self.port: int | None = None

    # -- lifecycle -----------------------------------------------------------------------

    async def start(self) -> int:
        """
        Bind and start serving; return the port.

        :raises OSError: the address cannot be bound (in use, not this machine's).
        """
        app = web.Application()
        app.router.add_post(self.config.path, self._handle)
        owner = self

        class _Access(AbstractAccessLogger):
            """One debug line per request, the token redacted."""

            def log(self, request: web.BaseRequest, response: web.StreamResponse,
                    time: float) -> None:
                owner._log('debug', f'{request.remote} "{request.method} '
                                    f'{redact(request.path_qs)}" {response.status} '
                                    f'{response.body_length} bytes {time * 1e3:.1f} ms')

        self._runner = web.AppRunner(app, handle_signals=False, access_log_class=_Access,
                                     auto_decompress=False, lingering_time=0.0,
                                     keepalive_timeout=self.config.read_timeout)
        await self._runner.setup()
        handler = self._runner.server
        cap = self.config.max_connections

        def factory() -> asyncio.Protocol:
            if len(self._open) >= cap:
                self.refused['too_many_connections'] += 1
                return _Guard(self, None)
            return _Guard(self, handler())

        loop = asyncio.get_running_loop()
        try:
            self._server = await loop.create_server(factory, self.config.host, self.config.port,
                                                    ssl=self.config.ssl_context)
        except BaseException:
            await self._runner.cleanup()
            raise
        self.port = int(self._server.sockets[0].getsockname()[1])
        self._tick = asyncio.ensure_future(self._housekeeping())
        return self.port

    async def stop(self) -> None:
        """Stop accepting, close every connection, stop the housekeeping."""
        if self._tick is not None:
            self._tick.cancel()
            try:
                await self._tick
            except asyncio.CancelledError:
                pass
        if self._server is not None:
            self._server.close()
        if self._runner is not None:
            await self._runner.cleanup()
        for guard in list(self._open):
            if guard.transport is not None:
                guard.transport.close()

    @property
    def open_connections(self) -> int:
        """Return the connections open now."""
        return len(self._open)

    async def _housekeeping(self) -> None:
        """Reorder timeouts, the session timeout and idle connections, every :data:`TICK_S`."""
        while True:
            await asyncio.sleep(TICK_S)
            now = time.monotonic_ns()
            for item in self.order.due(now):
                self._take(*item)
            if (self.session_id is not None
                    and now - self._last_ns > self.config.session_timeout * 1e9):
                self._end_session(f'session {self.session_id!r} silent for '
                                  f'{self.config.session_timeout:g} s: ended')
            idle_ns = self.config.read_timeout * 1e9
            for guard in list(self._open):
                if (now - guard.last_ns > idle_ns and guard.transport is not None
                        and guard.transport not in self._reading):
                    self._counts['idle_closed'] += 1
                    guard.transport.close()

    # -- sessions ------------------------------------------------------------------------

    def _end_session(self, reason: str) -> None:
        """Flush the merge; accept any session next."""
        for item in self.order.due(1 << 62):
            self._take(*item)
        self.pipeline.restart(reason)
        self.order.reset()
        self.parser.reset()
        self.session_id = None

    def _check_session(self, doc: PushDocument, now: int) -> None:
        """Start a session, or refuse a second one while the first is active (409)."""
        if self.session_id == doc.session_id:
            return
        if self.session_id is not None:
            silent = (now - self._last_ns) / 1e9
            if silent < self.config.session_timeout:
                raise _Refused(409, 'session_conflict', f'session {doc.session_id!r} refused: '
                               f'session {self.session_id!r} is active (last batch {silent:.1f} '
                               f's ago; another is accepted after '
                               f'{self.config.session_timeout:g} s of silence)')
            self._end_session(f'session {self.session_id!r} replaced by {doc.session_id!r}')
        self.session_id = doc.session_id
        self._counts['sessions'] += 1
        self._log('info', f'session {doc.session_id!r} from device {doc.device_id!r} started '
                          f'(messageId {doc.message_id})')

    # -- requests ------------------------------------------------------------------------

    async def _handle(self, request: web.Request) -> web.Response:
        """Check one POST (in the order of :data:`REFUSALS`) and take its batch."""
        try:
            await self._authorize(request)
            body = await self._read_body(request)
            try:
                doc = read_document(body)
            except PushError as err:
                raise _Refused(400, 'bad_request', err.message) from err
            now = time.monotonic_ns()
            self._check_session(doc, now)
        except _Refused as err:
            self.refused[err.reason] += 1
            level = 'debug' if err.reason == 'unauthorized' else 'warn'
            self._log(level, f'{request.remote}: {err.status} {err.message}')
            return web.json_response({'status': 'refused', 'error': err.message},
                                     status=err.status)
        self._last_ns = now
        arrival = self._now_ns()
        for item in self.order.offer(doc.message_id, (doc, arrival), now):
            self._take(*item)
        return web.json_response({'status': 'ok'})

    async def _authorize(self, request: web.Request) -> None:
        """Refuse a missing or wrong token (401), after a delay growing with failures."""
        token = self.config.token
        if token is None:
            return
        expected = token.encode()
        given = []
        auth = request.headers.get('Authorization', '')
        if auth[:7].lower() == 'bearer ':
            given.append(auth[7:].strip())
        if 'token' in request.query:
            given.append(request.query['token'])
        ok = False
        for g in given:  # every candidate compared, in constant time
            ok |= hmac.compare_digest(g.encode(), expected)
        remote = request.remote or '?'
        if ok:
            self._failures.pop(remote, None)
            return
        n = self._failures.pop(remote, 0) + 1
        self._failures[remote] = n
        while len(self._failures) > FAIL_MEMORY:
            del self._failures[next(iter(self._failures))]
        if n > 1:
            await asyncio.sleep(min(FAIL_DELAY_S * 2 ** (n - 2), FAIL_DELAY_MAX_S))
        what = 'wrong token' if given else 'no token (Authorization: Bearer, or ?token=)'
        raise _Refused(401, 'unauthorized', f'{what}; {n} failures in a row from {remote}')

    async def _read_body(self, request: web.Request) -> bytes:
        """Return the decoded body, refusing 415 (type, encoding), 413 (size) or 408 (time)."""
        if request.content_type != 'application/json':
            raise _Refused(415, 'unsupported_media', f'content type {request.content_type!r}: '
                           'expected application/json')
        encoding = request.headers.get('Content-Encoding', 'identity').strip().lower()
        if encoding not in ('identity', 'gzip', 'deflate'):
            raise _Refused(415, 'unsupported_media', f'content encoding {encoding!r}: expected '
                           'gzip, deflate or none')
        limit = self.config.max_batch_bytes
        length = request.content_length
        if length is not None and length > limit:
            raise _Refused(413, 'too_large', f'body of {length} bytes (Content-Length) over '
                           f'max_batch_bytes {limit}')
        transport = request.transport
        if transport is not None:
            self._reading.add(transport)
        try:
            return await asyncio.wait_for(self._read_limited(request, encoding, limit),
                                          self.config.read_timeout)
        except asyncio.TimeoutError as err:
            raise _Refused(408, 'timeout', f'body not received within read_timeout '
                           f'{self.config.read_timeout:g} s') from err
        finally:
            self._reading.discard(transport)

    @staticmethod
    async def _read_limited(request: web.Request, encoding: str, limit: int) -> bytes:
        """Read and decode the body, never holding more than ``limit`` + 1 decoded bytes."""
        inflate = None
        if encoding != 'identity':
            inflate = zlib.decompressobj(wbits=(16 if encoding == 'gzip' else 0)
                                         + zlib.MAX_WBITS)
        out = bytearray()
        while True:
            chunk = await request.content.read(CHUNK)
            if not chunk:
                break
            if inflate is None:
                out += chunk
            else:
                data = chunk
                while data and len(out) <= limit:
                    try:
                        out += inflate.decompress(data, limit + 1 - len(out))
                    except zlib.error as err:
                        raise _Refused(400, 'bad_request', f'body: not valid {encoding} '
                                       f'({err})') from err
                    data = inflate.unconsumed_tail
            if len(out) > limit:
                what = 'decoded ' if inflate is not None else ''
                raise _Refused(413, 'too_large', f'{what}body over max_batch_bytes {limit}')
        if inflate is not None and not inflate.eof:
            raise _Refused(400, 'bad_request', f'body: truncated {encoding} stream')
        return bytes(out)

    def _take(self, doc: PushDocument, arrival_ns: int) -> None:
        """Apply one released batch: parse into the session, hand the samples on."""
        batch = self.parser.apply(doc)
        self._counts['accepted'] += 1
        for name, n in batch.foreign.items():
            self.foreign[name] = self.foreign.get(name, 0) + n
        self._counts['nonfinite'] += batch.dropped_nonfinite
        self._counts['unpaired'] += batch.unpaired
        self.pipeline.add(batch.accel, batch.gyro, arrival_ns)

    def counts(self) -> dict[str, Any]:
        """Return every counter by name (refusals, order, samples), for logs and tests."""
        out: dict[str, Any] = dict(self._counts)
        out.update({f'refused_{k}': v for k, v in self.refused.items()})
        out.update(self.order.counts())
        out['foreign'] = dict(self.foreign)
        return out

    def describe(self) -> str:
        """Return one log line of the counters (no token, no payload)."""
        c = self.counts()
        refused = ', '.join(f'{k} {v}' for k, v in self.refused.items() if v) or 'none'
        foreign = ', '.join(f'{k} {v}' for k, v in sorted(self.foreign.items())) or 'none'
        return (f'push: {c["accepted"]} batches accepted, refused: {refused}; duplicate '
                f'{c["duplicate"]}, too late {c["too_late"]}, missing {c["missing"]}; foreign '
                f'sensors: {foreign}; {json.dumps(self.pipeline.counters.as_dict())}')
