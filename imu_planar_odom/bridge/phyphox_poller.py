"""
phyphox's remote access, polled: the accelerometer (with g) and the gyroscope, UTC-stamped.

:class:`PhyphoxPoller` reads ``/config``, ``/time`` and ``/get`` every ``poll_period``, and
hands each answer's new samples, stamped (:mod:`~imu_planar_odom.bridge.phyphox_timebase`), to
a :class:`PhyphoxSink`, through pauses, outages, bad answers and restarts:
docs/phyphox_protocol.md, *Polling* and *Restarts*.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from typing import Protocol

import aiohttp
from imu_planar_odom.bridge.phyphox_protocol import (
    decode_json, get_query, GetAnswer, new_rows, parse_config, parse_get, parse_time,
    PhyphoxConfig, PhyphoxError, same_experiment, SHOW_MAX, Status, TimeEvent, went_backwards)
from imu_planar_odom.bridge.phyphox_timebase import TimeBase
from imu_planar_odom.bridge.pipeline import Log, Sample
import yarl


class PhyphoxSink(Protocol):
    """What :class:`PhyphoxPoller` hands the samples to."""

    def add(self, accel: Sequence[Sample], gyro: Sequence[Sample], arrival_ns: int) -> object:
        """
        Take the new samples of one answer (at least one), like :meth:`.BridgePipeline.add`.

        ``accel`` (m/s² with g) and ``gyro`` (rad/s) each in stamp order, ``(UTC epoch ns, x,
        y, z)``, phone frame; ``arrival_ns``: ``now_ns()`` when the answer arrived, ns.
        """

    def restart(self, reason: str) -> object:
        """Forget the session: the measurement was cleared or restarted (``reason`` says)."""


class _Unreachable(Exception):
    """A request that failed on the way: connection, timeout, or HTTP 5xx."""


class _ConfigRetry(Exception):
    """``/config`` names an experiment without the sensors: logged already; retried."""


#: Bad ``/time`` answers in a row after which the poller goes on without it.
TIME_FAILURES_MAX = 5

#: The counters of :meth:`PhyphoxPoller.counts`.
COUNTERS = ('requests', 'polls', 'errors', 'outages', 'bad_answers', 'config_errors',
            'config_reads', 'time_reads', 'samples_accel', 'samples_gyro', 'nonfinite',
            'repeated', 'unpaired', 'restarts')


class PhyphoxPoller:
    """
    Poll phyphox's remote access into a sink until cancelled (``docs/phyphox_protocol.md``).

    :param url: the address the app shows, e.g. ``http://192.168.1.20:8080``.
    :param sink: takes the samples and the restarts.
    :param now_ns: the receiving clock, ns (the arrival time of each answer).
    :param poll_period: period of the ``/get`` requests, s.
    :param timeout: limit of each request, s.
    :param log: ``log(level, message)`` (:data:`~imu_planar_odom.bridge.pipeline.Log`).
    :param max_backoff: longest wait between retries after failures, s.
    :param time_check_period: how often ``/time`` is read again while measuring, s.
    :raises ValueError: a URL that is not http(s)://host[:port], or a period out of range.
    """

    def __init__(self, url: str, sink: PhyphoxSink, now_ns: Callable[[], int], *,
                 poll_period: float = 0.1, timeout: float = 5.0, log: Log = lambda *_: None,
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
            pass  # logged already
        except _Unreachable as err:
            self._counts['errors'] += 1
            if self._outage_since is None:
                self._outage_since = asyncio.get_running_loop().time()
                self._outage_failures = 0
                self._counts['outages'] += 1
                self._log('warn', f'phyphox at {self.url} unreachable ({err}): is the app open '
                                  'in the foreground, with remote access on, on this network? '
                                  f'Retrying every {self.max_backoff:g} s at most')
            self._outage_failures += 1
        except PhyphoxError as err:
            self._problem('warn', f'phyphox: bad answer, ignored: {err.message}')
        else:
            self._failures = 0
            self._last_problem = None
            if self._outage_since is not None:
                down = asyncio.get_running_loop().time() - self._outage_since
                self._log('info', f'phyphox at {self.url} answers again after {down:.1f} s '
                                  f'({self._outage_failures} failed requests)')
                self._outage_since = None
                self._config_due = self._time_due = True  # the app may have been restarted
            return True
        self._failures += 1
        return False

    def _problem(self, level: str, message: str, counter: str = 'bad_answers') -> None:
        """Count a bad answer under ``counter``; log it unless it repeats the last problem."""
        self._counts[counter] += 1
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
            self._problem('error', f'phyphox: {err.message}', 'config_errors')
            raise _ConfigRetry(err.message) from err

    async def _load_config(self) -> None:
        """Read ``/config``; a changed experiment (crc32 or buffers) is a restart."""
        config = await self._fetch_config()
        old, self.config, self._config_due = self.config, config, False
        if old is None:
            self._log('info', f'phyphox experiment {config.title!r} (crc32 {config.crc32 or "?"}'
                              f'): accelerometer {"/".join(config.accel.names)}, gyroscope '
                              f'{"/".join(config.gyro.names)}')
        elif not same_experiment(old, config):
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
        same = (self.config is not None and same_experiment(self.config, config)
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
        if not went_backwards(answer, asked):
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
            out[k], repeated = self.timebase.stamp_rows(rows.rows, self._last_stamp[k])
            self._counts['repeated'] += repeated
            if out[k]:
                self._last_stamp[k] = out[k][-1][0]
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
