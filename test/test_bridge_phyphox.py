"""
phyphox's remote access: the parsers, the experiment file, and the poller against a stand-in.

The poller runs against :class:`phyphox_standin.PhyphoxStandin` on a real loopback socket,
which releases a recording as the app would measure it. The synthetic exact-once test runs in
real time; the real exports (every sample once: the same whatever the pace) and the fault
scenarios (pause, clear, new session, old app without ``/time``, outages, garbage, wrong
experiment) run faster than real time, which only the stand-in's clocks see. The
recordings in ``$IMU_PLANAR_ODOM_REAL_DATA`` (phyphox exports with no license) are read in
place and those tests are skipped when it is unset; synthetic arrays stand in otherwise.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
import contextlib
import copy
import csv
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any
from xml.etree import ElementTree

from imu_planar_odom.bridge.phyphox_poller import PhyphoxPoller
from imu_planar_odom.bridge.phyphox_protocol import (
    app_nudge, decode_json, get_query, new_rows, parse_config, parse_get, parse_time,
    PhyphoxError, request_threshold, SensorBuffers, TimeEvent)
from imu_planar_odom.bridge.phyphox_timebase import start_anchor_ns, TimeBase
from imu_planar_odom.bridge.pipeline import Sample
from imu_planar_odom.io.phone_csv import read_recording
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from phyphox_standin import (  # noqa: E402, I100, I202
    config_from_experiment, EXPERIMENT, PhyphoxStandin, read_export_csv)

T0_S = 1_751_223_251.305253  # the phone's clock at the first START, UTC epoch s
REAL_FOLDERS = ('phyphox_table_line_auschev', 'trobb20_L_path')
ACC = SensorBuffers('accelerometer', 'acc_time', 'accX', 'accY', 'accZ')
GYR = SensorBuffers('gyroscope', 'gyr_time', 'gyrX', 'gyrY', 'gyrZ')
FAST = 10.0  # stand-in speed of the fault scenarios
REAL_PACE = 4.0  # stand-in speed of the real exports: 0.4 s of samples per 0.1 s poll


def anchor_of(system_s: float, experiment_s: float) -> int:
    """Return the CSV reader's anchor: ``int(round(sys·1e9)) − int(round(exp·1e9))``."""
    return int(round(system_s * 1e9)) - int(round(experiment_s * 1e9))


def reader_stamps(t: np.ndarray, events: list[dict[str, Any]]) -> np.ndarray:
    """Return the stamps of ``t`` by the latest START at or before each, the reader's way."""
    starts = [e for e in events if e['event'] == 'START']
    froms = np.array([e['experimentTime'] for e in starts])
    anchors = np.array([anchor_of(e['systemTime'], e['experimentTime']) for e in starts],
                       dtype=np.int64)
    i = np.clip(np.searchsorted(froms, t, side='right') - 1, 0, None)
    return anchors[i] + np.round(t * 1e9).astype(np.int64)


def synthetic(duration: float = 3.0, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Return an accelerometer (~100 Hz, with g, one NaN) and a gyroscope (~200 Hz) recording."""
    rng = np.random.default_rng(seed)
    ta = 0.0021 + np.cumsum(rng.uniform(0.0085, 0.0115, int(duration * 100)))
    tg = 0.0033 + np.cumsum(rng.uniform(0.0043, 0.0057, int(duration * 200)))
    acc = np.column_stack([ta, 0.2 * np.sin(ta) + rng.normal(0, 0.02, ta.size),
                           -0.1 + rng.normal(0, 0.02, ta.size),
                           9.80665 + rng.normal(0, 0.02, ta.size)])
    gyr = np.column_stack([tg, rng.normal(0, 1e-3, tg.size), rng.normal(0, 1e-3, tg.size),
                           0.3 * np.sin(2 * tg)])
    acc[17, 2] = np.nan  # the app sends null; the poller drops the sample
    return acc, gyr


def finite(data: np.ndarray) -> np.ndarray:
    """Return the rows whose t, x, y and z are all finite."""
    return data[np.isfinite(data).all(axis=1)]


def real_folder(name: str) -> Path:
    """Return a real phyphox export, skipping the test without the real data."""
    root = os.environ.get('IMU_PLANAR_ODOM_REAL_DATA')
    if not root:
        pytest.skip('IMU_PLANAR_ODOM_REAL_DATA is not set')
    path = Path(root) / name
    if not path.is_dir():
        pytest.skip(f'{path} is missing')
    return path


@pytest.fixture
def recording() -> tuple[np.ndarray, np.ndarray]:
    """Return the real export phyphox_table_line_auschev when available, else synthetic."""
    root = os.environ.get('IMU_PLANAR_ODOM_REAL_DATA')
    folder = Path(root) / REAL_FOLDERS[0] if root else None
    if folder is not None and folder.is_dir():
        return (read_export_csv(folder / 'Accelerometer.csv'),
                read_export_csv(folder / 'Gyroscope.csv'))
    return synthetic()


# --- /config -----------------------------------------------------------------------------------


def android_config(**over: Any) -> dict[str, Any]:
    """Return a ``/config`` answer as phyphox-android builds it (audio and Bluetooth too)."""
    doc = {'crc32': '44c5dc97', 'title': 'IMU planar odometry', 'localTitle': 'IMU',
           'category': 'imu_planar_odom', 'localCategory': 'imu_planar_odom',
           'buffers': [{'name': n, 'size': 0} for n in ('acc_time', 'accX', 'gyr_time')],
           'inputs': [
               {'source': 'audio', 'outputs': [{'out': 'recording'}, {'rate': 'rate'}]},
               {'source': 'accelerometer', 'outputs': [{'x': 'accX'}, {'y': 'accY'},
                                                       {'z': 'accZ'}, {'abs': 'acc'},
                                                       {'t': 'acc_time'}]},
               {'source': 'gyroscope', 'outputs': [{'x': 'gyrX'}, {'y': 'gyrY'},
                                                   {'z': 'gyrZ'}, {'t': 'gyr_time'}]},
               {'source': 'bluetooth'}],
           'export': []}
    doc.update(over)
    return doc


def test_parse_config_finds_both_sensors() -> None:
    config = parse_config(android_config())
    assert (config.accel, config.gyro) == (ACC, GYR)
    assert config.crc32 == '44c5dc97'


def test_parse_config_takes_the_first_complete_input() -> None:
    doc = android_config()
    doc['inputs'].insert(0, {'source': 'accelerometer', 'outputs': [{'x': 'a'}, {'y': 'b'}]})
    assert parse_config(doc).accel == ACC


def test_parse_config_without_g_says_what_to_load() -> None:
    doc = android_config(title='Acceleration (without g)')
    doc['inputs'][1]['source'] = 'linear_acceleration'
    with pytest.raises(PhyphoxError) as err:
        parse_config(doc)
    message = err.value.message
    assert "'Acceleration (without g)'" in message
    assert 'no accelerometer input' in message
    assert 'audio, linear_acceleration, gyroscope, bluetooth' in message
    assert 'acceleration without g' in message
    assert 'config/imu_planar_odom.phyphox' in message


def test_parse_config_needs_a_time_output() -> None:
    doc = android_config()
    doc['inputs'][2]['outputs'].pop()  # the gyroscope's t
    with pytest.raises(PhyphoxError, match='no gyroscope input with x, y, z and t'):
        parse_config(doc)


@pytest.mark.parametrize('doc, match', [
    ([], 'expected an object'),
    ({'title': 'x'}, r'inputs: null; expected a list'),
    ({'inputs': {}}, 'inputs: an object'),
    ({'inputs': [3]}, r'inputs\[0\]: 3'),
    ({'inputs': [{'source': 3}]}, r'inputs\[0\]\.source: 3'),
    ({'inputs': [{'source': 'gyroscope', 'outputs': 'gyrX'}]}, 'outputs'),
    ({'inputs': [{'source': 'gyroscope', 'outputs': [{'x': 1}]}]}, r'outputs\[0\]\.x: 1'),
])
def test_parse_config_refuses_other_schemas(doc: Any, match: str) -> None:
    with pytest.raises(PhyphoxError, match=match):
        parse_config(doc)


def test_experiment_file_gives_the_buffers_and_the_reader_columns(tmp_path: Path) -> None:
    root = ElementTree.parse(EXPERIMENT).getroot()
    assert root.tag == 'phyphox' and root.get('version')
    assert 'lay the phone flat, screen up; keep it still for the first seconds' in (
        root.findtext('description') or '').lower()
    containers = {(c.text or '').strip() for c in root.iterfind('data-containers/container')}
    sensors = {s.get('type'): s for s in root.iterfind('input/sensor')}
    assert set(sensors) == {'accelerometer', 'gyroscope'}
    assert all(s.get('rate') == '0' for s in sensors.values())  # as fast as possible
    used = {(e.text or '').strip() for e in root.iter() if e.tag in ('output', 'input', 'data')
            and e.text and e.text.strip()}
    assert used <= containers

    # The /config the app builds from it names the buffers the parser looks for.
    config = parse_config(config_from_experiment(EXPERIMENT))
    assert (config.accel, config.gyro) == (ACC, GYR)
    assert config.title == 'IMU planar odometry' and len(config.crc32) >= 6

    # Its CSV export is read by the project's phyphox reader as acceleration with g.
    rng = np.random.default_rng(3)
    t = 0.0031 + np.arange(300) * 0.01
    data = {'Accelerometer': np.column_stack([t, rng.normal(0, 0.1, (t.size, 2)),
                                              9.81 + rng.normal(0, 0.1, t.size)]),
            'Gyroscope': np.column_stack([t, rng.normal(0, 0.01, (t.size, 3))])}
    for s in root.iterfind('export/set'):
        name = s.get('name')
        with (tmp_path / f'{name}.csv').open('w', newline='') as f:
            writer = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC)
            writer.writerow([d.get('name') for d in s.iterfind('data')])
            writer.writerows(data[name].tolist())
    rec = read_recording([tmp_path], fmt='phyphox', start_time_ns=int(T0_S * 1e9))
    assert not any('linear' in note for note in rec.notes)
    assert np.array_equal(rec.gyro, data['Gyroscope'][:, 1:])
    assert np.allclose(rec.accel, data['Accelerometer'][:, 1:])


# --- /get --------------------------------------------------------------------------------------


def test_get_query_sends_the_literal_pipe_and_takes_the_nudge_off() -> None:
    assert get_query(ACC, GYR, (None, None)) == (
        'accX=full&accY=full&accZ=full&acc_time=full&'
        'gyrX=full&gyrY=full&gyrZ=full&gyr_time=full')
    query = get_query(ACC, GYR, (12.3, None))
    thr = repr(12.3 - 1e-6)
    assert query.startswith(f'accX={thr}|acc_time&accY={thr}|acc_time&accZ={thr}|acc_time&'
                            f'acc_time={thr}&gyrX=full')
    odd = SensorBuffers('accelerometer', 'a t&b', 'x=1', 'y|2', 'zé')
    assert get_query(odd, GYR, (0.0, 1.0)).startswith(
        'x%3D1=0.0|a%20t%26b&y%7C2=0.0|a%20t%26b&z%C3%A9=0.0|a%20t%26b&a%20t%26b=0.0&')


@pytest.mark.parametrize('t', [0.0, 1e-9, 0.0031, 0.5, 1.0, 9.99999, 10.0, 12.345678901,
                               999.9999, 3600.25, 86400.0, 1e6 + 0.125])
def test_request_threshold_undoes_the_apps_nudge(t: float) -> None:
    sent = request_threshold(t)
    cut = sent + app_nudge(sent)  # what the app compares against
    assert cut <= t * (1 + 1e-15)  # nothing after t is lost...
    assert cut >= t - 2 * app_nudge(t) - 1e-300  # ...and little before it comes again
    assert '+' not in repr(sent)


def test_app_nudge_values() -> None:
    assert app_nudge(0.0) == 0.0 and app_nudge(math.inf) == 0.0
    assert app_nudge(12.3) == pytest.approx(1e-6)
    assert app_nudge(-12.3) == pytest.approx(1e-6)
    assert app_nudge(1234.5) == pytest.approx(1e-4)


def get_doc(acc: list[list[Any]], gyr: list[list[Any]], mode: str = 'partial',
            session: str = '3fa9c1', measuring: bool = True) -> dict[str, Any]:
    """Return a ``/get`` answer: per sensor the t, x, y, z value lists."""
    buffers = {}
    for names, columns in ((ACC, acc), (GYR, gyr)):
        for name, values in zip(names.names, columns):
            buffers[name] = {'size': 0, 'updateMode': mode, 'buffer': values}
    return {'buffer': buffers, 'status': {'session': session, 'measuring': measuring,
                                          'timedRun': False, 'countDown': 0}}


def test_parse_get_android_text() -> None:
    # Android writes "0.#######E0" numbers, null for NaN and inf, one status object.
    body = ('{"buffer":{\n"accX":{"size":0,"updateMode":"partial", "buffer":[1.365161E-1,'
            'null]},\n"accY":{"size":0,"updateMode":"partial", "buffer":[2.402504E-1,0E0]},\n'
            '"accZ":{"size":0,"updateMode":"partial", "buffer":[9.849668E0,9.8E0]},\n'
            '"acc_time":{"size":0,"updateMode":"partial", "buffer":[3.178875E-3,1.324888E-2]},'
            '\n"gyrX":{"size":0,"updateMode":"partial", "buffer":[]},\n"gyrY":{"size":0,'
            '"updateMode":"partial", "buffer":[]},\n"gyrZ":{"size":0,"updateMode":"partial", '
            '"buffer":[]},\n"gyr_time":{"size":0,"updateMode":"partial", "buffer":[]}\n},\n'
            '"status":{\n"session":"0f3a2b", "measuring":true, "timedRun":false, '
            '"countDown":0\n}\n}\n').encode()
    answer = parse_get(decode_json(body, '/get'), ACC, GYR)
    assert answer.status.session == '0f3a2b' and answer.status.measuring
    assert answer.accel.rows[0] == (3.178875e-3, 1.365161e-1, 2.402504e-1, 9.849668)
    assert math.isnan(answer.accel.rows[1][1]) and answer.accel.rows[1][2] == 0.0
    assert answer.gyro.rows == [] and not answer.accel.full and answer.accel.unpaired == 0


def test_parse_get_takes_the_common_prefix() -> None:
    doc = get_doc([[1.0, 2.0, 3.0], [0.1, 0.2, 0.3], [0.0, 0.0], [9.8, 9.8, 9.8]],
                  [[1.5], [0.0], [0.0], [0.5]], mode='full')
    answer = parse_get(doc, ACC, GYR)
    assert answer.accel.rows == [(1.0, 0.1, 0.0, 9.8), (2.0, 0.2, 0.0, 9.8)]
    assert answer.accel.unpaired == 3 and answer.accel.full and answer.gyro.full
    # The threshold is the last time taken: the third sample comes with the next answer.
    assert new_rows(answer.accel.rows, None).last_t == 2.0


def test_new_rows_drops_repeats_and_nonfinite() -> None:
    nan = math.nan
    rows = [(1.0, 0.0, 0.0, 9.8), (2.0, 0.0, 0.0, 9.8), (2.5, nan, 0.0, 9.8), (nan, 0.0, 0.0, 0.0),
            (2.5, 1.0, 1.0, 1.0), (3.0, 0.0, math.inf, 9.8), (4.0, 0.1, 0.2, 9.7)]
    out = new_rows(rows, 1.0)
    assert out.rows == [(2.0, 0.0, 0.0, 9.8), (4.0, 0.1, 0.2, 9.7)]
    assert (out.last_t, out.nonfinite, out.repeated) == (4.0, 3, 2)
    assert new_rows([(1.0, 0.0, 0.0, 0.0)], 1.0).last_t is None
    assert new_rows([], None) == new_rows([], None)


@pytest.mark.parametrize('doc, match', [
    ([], 'expected an object'),
    ({'buffer': {}}, 'status: null'),
    ({'buffer': {}, 'status': {'measuring': 'yes'}}, "measuring: 'yes'"),
    ({'buffer': [], 'status': {'measuring': True}}, 'buffer: a list'),
    ({'buffer': {}, 'status': {'measuring': True}}, "buffer 'acc_time' missing"),
    (get_doc([[1.0], [True], [0.0], [0.0]], [[], [], [], []]), r'accX\.buffer\[0\]: true'),
    (get_doc([[1.0], [[1]], [0.0], [0.0]], [[], [], [], []]), 'a list of 1 item'),
    ({'buffer': {'acc_time': [1.0]}, 'status': {'measuring': True}},
     'buffer.acc_time: a list'),
])
def test_parse_get_refuses_other_schemas(doc: Any, match: str) -> None:
    with pytest.raises(PhyphoxError, match=match):
        parse_get(doc, ACC, GYR)


@pytest.mark.parametrize('body, match', [
    (b'', 'empty'), (b'  \n', 'empty'), (b'<html>busy</html>', 'not valid JSON'),
    (b'\xff\xfe\xfa', 'not'), (b'{"a": ', 'not valid JSON'),
])
def test_decode_json_errors(body: bytes, match: str) -> None:
    with pytest.raises(PhyphoxError, match=match):
        decode_json(body, '/get')


# --- /time -------------------------------------------------------------------------------------


EVENTS = [TimeEvent('START', 0.0, T0_S), TimeEvent('PAUSE', 2.5, T0_S + 2.5),
          TimeEvent('START', 2.5, T0_S + 10.125), TimeEvent('PAUSE', 4.0, T0_S + 11.625)]


def test_time_mapping_is_the_readers_arithmetic_across_pauses() -> None:
    t = np.array([0.0031, 1.0, 2.4999, 2.5, 2.5001, 3.9999, 4.0])
    dicts = [{'event': e.event, 'experimentTime': e.experiment_time,
              'systemTime': e.system_time} for e in EVENTS]
    expected = reader_stamps(t, dicts)
    assert [TimeBase(EVENTS).stamp_ns(float(x)) for x in t] == expected.tolist()
    a0, a1 = anchor_of(T0_S, 0.0), anchor_of(T0_S + 10.125, 2.5)
    assert expected[1] == a0 + 1_000_000_000 and expected[4] == a1 + 2_500_100_000
    assert start_anchor_ns(EVENTS[2]) == a1
    assert TimeBase(EVENTS).stamp_ns(-0.5) == a0 - 500_000_000  # before the first START
    assert TimeBase([]).anchor_ns(1.0) is None and TimeBase(EVENTS[1:2]).anchor_ns(1.0) is None


def test_time_base_coverage() -> None:
    tb = TimeBase(EVENTS)
    assert tb.covers(3.9) and tb.covers(4.0) and not tb.covers(4.01)  # paused at 4.0
    assert TimeBase(EVENTS[:3]).covers(1e6)
    assert not TimeBase([]).covers(0.0) and TimeBase([]).first_start is None
    assert TimeBase(EVENTS).first_start == EVENTS[0]
    arrival = TimeBase(None)
    assert arrival.from_arrival and not arrival.covers(0.0)
    assert arrival.add_arrival_anchor(0.01, 0.09, 5_000_000_000) == 4_910_000_000
    assert arrival.stamp_ns(0.05) == 4_960_000_000


def test_parse_time() -> None:
    doc = [{'event': 'START', 'experimentTime': 0.0, 'systemTime': 1700000000.123},
           {'event': 'PAUSE', 'experimentTime': 5, 'systemTime': 1700000005.123}]
    assert parse_time(doc) == [TimeEvent('START', 0.0, 1700000000.123),
                               TimeEvent('PAUSE', 5.0, 1700000005.123)]
    assert parse_time([]) == []
    for bad, match in (({}, 'expected a list'), ([1], r'\[0\]: 1'),
                       ([{'event': 'START', 'experimentTime': None, 'systemTime': 1.0}],
                        'experimentTime: null'),
                       ([{'event': 'START', 'experimentTime': 0.0, 'systemTime': True}],
                        'systemTime: true')):
        with pytest.raises(PhyphoxError, match=match):
            parse_time(bad)


def test_poller_refuses_a_bad_url() -> None:
    with pytest.raises(ValueError, match='expected http://HOST:PORT'):
        PhyphoxPoller('192.168.1.20:8080', Recorder(), time.time_ns)
    with pytest.raises(ValueError, match='poll_period'):
        PhyphoxPoller('http://192.168.1.20:8080', Recorder(), time.time_ns, poll_period=0)


# --- the poller against the stand-in ------------------------------------------------------------


class Recorder:
    """A sink that keeps everything it is handed."""

    def __init__(self) -> None:
        self.accel: list[Sample] = []
        self.gyro: list[Sample] = []
        self.calls: list[tuple[list[Sample], list[Sample], int]] = []
        self.restarts: list[tuple[str, int, int]] = []

    def add(self, accel: list[Sample], gyro: list[Sample], arrival_ns: int) -> None:
        assert accel or gyro
        self.accel += accel
        self.gyro += gyro
        self.calls.append((list(accel), list(gyro), arrival_ns))

    def restart(self, reason: str) -> None:
        self.restarts.append((reason, len(self.accel), len(self.gyro)))


class Harness:
    """The poller running in this thread's loop, and conditions to wait for."""

    def __init__(self, poller: PhyphoxPoller, task: asyncio.Task[None], sink: Recorder,
                 logs: list[tuple[str, str]]) -> None:
        self.poller, self.task, self.sink, self.logs = poller, task, sink, logs

    async def until(self, cond: Callable[[], bool], what: str, timeout: float = 10.0) -> None:
        """Wait for ``cond`` (checked every 5 ms) at most ``timeout`` s; fail naming ``what``."""
        deadline = asyncio.get_running_loop().time() + timeout
        while not cond():
            if self.task.done():
                self.task.result()
                raise AssertionError(f'the poller stopped before {what}')
            if asyncio.get_running_loop().time() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}; '
                                     f'counts {self.poller.counts()}; logs {self.logs}')
            await asyncio.sleep(0.005)

    def logged(self, text: str, level: str | None = None) -> int:
        """Return how many log lines contain ``text`` (at ``level``)."""
        return sum(text in m and level in (None, lv) for lv, m in self.logs)


def run_poller(standin: PhyphoxStandin, scenario: Callable[[Harness], Awaitable[None]],
               **kwargs: Any) -> Harness:
    """Serve ``standin``, run a poller into a :class:`Recorder` during ``scenario``."""
    sink, logs = Recorder(), []
    kwargs.setdefault('poll_period', 0.02)
    kwargs.setdefault('max_backoff', 0.2)
    with standin.running() as url:
        async def main() -> Harness:
            poller = PhyphoxPoller(url, sink, time.time_ns,
                                   log=lambda level, m: logs.append((level, m)), **kwargs)
            h = Harness(poller, asyncio.ensure_future(poller.run()), sink, logs)
            try:
                await scenario(h)
                assert not h.task.done()
            finally:
                h.task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await h.task
            return h
        return asyncio.run(main())


def all_in(h: Harness, acc: np.ndarray, gyr: np.ndarray, a0: int = 0, g0: int = 0
           ) -> Callable[[], bool]:
    """Return a condition: the sink holds every finite sample after ``a0``/``g0`` of before."""
    na, ng = len(finite(acc)), len(finite(gyr))
    return lambda: len(h.sink.accel) >= a0 + na and len(h.sink.gyro) >= g0 + ng


def check_samples(got: list[Sample], data: np.ndarray, events: list[dict[str, Any]]) -> None:
    """Assert ``got`` is every finite row of ``data`` once, in order, stamped from ``events``."""
    data = finite(data)
    assert len(got) == len(data)
    stamps = np.array([s[0] for s in got], dtype=np.int64)
    assert np.array_equal(stamps, reader_stamps(data[:, 0], events))
    assert np.all(np.diff(stamps) > 0)
    assert np.array_equal(np.array([s[1:] for s in got]), data[:, 1:])  # bit for bit


def check_order(h: Harness) -> None:
    """Assert each call hands over stamps in order, and after the previous call's."""
    for k in (0, 1):
        stamps = [s[0] for call in h.sink.calls for s in call[k]]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))


def exact_once(standin: PhyphoxStandin, poll_period: float = 0.1) -> Harness:
    """Run the whole recording through the poller; check every sample came once."""
    async def scenario(h: Harness) -> None:
        await h.until(all_in(h, standin.accel, standin.gyro), 'every sample',
                      timeout=standin.accel[-1, 0] / standin.speed + 10.0)
    h = run_poller(standin, scenario, poll_period=poll_period)
    check_samples(h.sink.accel, standin.accel, standin.events)
    check_samples(h.sink.gyro, standin.gyro, standin.events)
    check_order(h)
    assert h.sink.restarts == [] and h.poller.counts()['bad_answers'] == 0
    assert any('|acc_time' in r for r in standin.requests)  # the literal form went out
    assert len(standin.events) == 1 and standin.events[0]['systemTime'] == T0_S
    return h


@pytest.mark.realdata
@pytest.mark.parametrize('name', REAL_FOLDERS)
@pytest.mark.slow
def test_poller_real_export_every_sample_once(name: str) -> None:
    folder = real_folder(name)
    standin = PhyphoxStandin.from_export(folder, start_system_time=T0_S, speed=REAL_PACE)
    h = exact_once(standin)
    # The same stamps and values as the project's reader with --start-time at the START.
    rec = read_recording([folder / 'Accelerometer.csv', folder / 'Gyroscope.csv'],
                         fmt='phyphox', start_time_ns=anchor_of(T0_S, 0.0))
    gyro = {s[0]: s[1:] for s in h.sink.gyro}
    assert all(tuple(rec.gyro[i]) == gyro[int(ns)] for i, ns in enumerate(rec.stamp_ns))
    assert h.poller.counts()['nonfinite'] == 0


def test_poller_synthetic_every_sample_once() -> None:
    acc, gyr = synthetic(1.5)
    h = exact_once(PhyphoxStandin(acc, gyr, start_system_time=T0_S))
    counts = h.poller.counts()
    assert counts['nonfinite'] == 1 and counts['samples_accel'] == len(acc) - 1
    assert counts['restarts'] == counts['errors'] == 0 and counts['time_reads'] >= 1


def test_poller_pause_and_resume(recording: tuple[np.ndarray, np.ndarray]) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: standin.experiment_time() > 0.4 * acc[-1, 0], 'mid-recording')
        standin.pause()
        paused_at = standin.events[-1]['systemTime']
        await h.until(lambda: h.poller.measuring is False, 'the pause seen')
        await h.until(lambda: standin.system_time() > paused_at + 2.0, 'a 2 s pause')
        standin.start()
        await h.until(all_in(h, acc, gyr), 'every sample')

    h = run_poller(standin, scenario)
    assert [e['event'] for e in standin.events] == ['START', 'PAUSE', 'START']
    check_samples(h.sink.accel, acc, standin.events)
    check_samples(h.sink.gyro, gyr, standin.events)
    check_order(h)
    assert h.sink.restarts == []
    assert h.logged('measurement paused') == 1 and h.logged('running again') == 1
    # After the resume the stamps follow the phone's clock: later than the reader's.
    resumed = standin.events[2]
    shift = anchor_of(resumed['systemTime'], resumed['experimentTime']) - anchor_of(T0_S, 0.0)
    assert shift >= 2_000_000_000
    last = finite(acc)[-1, 0]
    assert h.sink.accel[-1][0] == anchor_of(T0_S, 0.0) + round(last * 1e9) + shift


def test_poller_clear_and_start_again(recording: tuple[np.ndarray, np.ndarray]) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)
    first: list[dict[str, Any]] = []

    async def scenario(h: Harness) -> None:
        await h.until(lambda: len(h.sink.gyro) > len(gyr) // 3, 'a third of the samples')
        first.extend(standin.events)
        standin.clear()
        await h.until(lambda: len(h.sink.restarts) == 1, 'the restart')
        standin.start()
        _, na, ng = h.sink.restarts[0]
        await h.until(all_in(h, acc, gyr, na, ng), 'the new measurement')

    h = run_poller(standin, scenario)
    reason, na, ng = h.sink.restarts[0]
    assert len(h.sink.restarts) == 1 and 'cleared' in reason
    # Before: a prefix of the recording; after: all of it again, on the new START.
    check_samples(h.sink.accel[:na], finite(acc)[:na], first)
    check_samples(h.sink.gyro[:ng], gyr[:ng], first)
    check_samples(h.sink.accel[na:], acc, standin.events)
    check_samples(h.sink.gyro[ng:], gyr, standin.events)
    assert standin.events[0]['systemTime'] > first[0]['systemTime']
    assert h.poller.counts()['restarts'] == 1


def test_poller_new_session_restarts(recording: tuple[np.ndarray, np.ndarray]) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: len(h.sink.gyro) > len(gyr) // 3, 'a third of the samples')
        standin.new_session('9c0d11')
        await h.until(lambda: len(h.sink.restarts) == 1, 'the restart')
        _, na, ng = h.sink.restarts[0]
        await h.until(all_in(h, acc, gyr, na, ng), 'the new session')

    h = run_poller(standin, scenario)
    reason, na, ng = h.sink.restarts[0]
    assert len(h.sink.restarts) == 1 and "session changed ('3fa9c1' -> '9c0d11')" in reason
    check_samples(h.sink.accel[na:], acc, standin.events)
    check_samples(h.sink.gyro[ng:], gyr, standin.events)
    assert h.poller.session == '9c0d11'


def test_poller_old_app_without_time(recording: tuple[np.ndarray, np.ndarray]) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST,
                             time_endpoint=False)

    async def scenario(h: Harness) -> None:
        await h.until(all_in(h, acc, gyr), 'every sample')

    h = run_poller(standin, scenario)
    assert h.logged('has no /time', 'info') == 1 and h.logged('anchored at the arrival') == 1
    # The newest sample of the first answer is stamped with its arrival time...
    accel, gyro, arrival = h.sink.calls[0]
    assert max(s[0] for s in accel + gyro) == arrival
    newest = max(s[0] for s in accel + gyro)
    t_newest = max(list(finite(acc)[:len(accel), 0]) + list(gyr[:len(gyro), 0]))
    anchor = newest - round(t_newest * 1e9)
    # ...and every other by its experiment time from there, with the same arithmetic.
    for got, data in ((h.sink.accel, finite(acc)), (h.sink.gyro, gyr)):
        assert len(got) == len(data)
        assert [s[0] for s in got] == (anchor + np.round(data[:, 0] * 1e9).astype(np.int64)
                                       ).tolist()
        assert np.array_equal(np.array([s[1:] for s in got]), data[:, 1:])
    assert h.sink.restarts == []


def test_poller_old_app_anchors_again_after_a_pause() -> None:
    acc, gyr = synthetic(1.0)  # in real time: arrival times are real
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, time_endpoint=False)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: len(h.sink.gyro) > len(gyr) // 2, 'half of the samples')
        standin.pause()
        await h.until(lambda: h.poller.measuring is False, 'the pause seen')
        resume_after = time.monotonic() + 0.3
        await h.until(lambda: time.monotonic() > resume_after, 'a 0.3 s pause')
        standin.start()
        await h.until(all_in(h, acc, gyr), 'every sample')

    h = run_poller(standin, scenario)
    assert h.logged('anchored at the arrival') == 2 and h.sink.restarts == []
    paused_at = standin.events[1]['experimentTime']
    for got, data in ((h.sink.accel, finite(acc)), (h.sink.gyro, gyr)):
        assert len(got) == len(data)
        stamps = np.array([s[0] for s in got]) - np.round(data[:, 0] * 1e9).astype(np.int64)
        before, after = stamps[data[:, 0] <= paused_at], stamps[data[:, 0] > paused_at]
        assert len(set(before)) == 1 and len(set(after)) == 1  # one anchor each
        assert after[0] - before[0] > 250_000_000  # the pause, on the arrival clock
        assert np.all(np.diff([s[0] for s in got]) > 0)
        assert np.array_equal(np.array([s[1:] for s in got]), data[:, 1:])


@pytest.mark.parametrize('mode', ['refuse', 'drop', '500'])
def test_poller_outage_loses_nothing(recording: tuple[np.ndarray, np.ndarray],
                                     mode: str) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: len(h.sink.gyro) > len(gyr) // 4, 'a quarter of the samples')
        standin.outage(mode)
        await h.until(lambda: h.poller.counts()['errors'] >= 3, 'three failed requests')
        if mode == 'refuse':
            standin.session = '1893220'  # iOS: a new id when its server starts again
        standin.end_outage()
        await h.until(all_in(h, acc, gyr), 'every sample')
        await h.until(lambda: h.poller.counts()['config_reads'] >= 2, '/config read again')

    h = run_poller(standin, scenario)
    check_samples(h.sink.accel, acc, standin.events)
    check_samples(h.sink.gyro, gyr, standin.events)
    check_order(h)
    assert h.sink.restarts == []
    assert h.logged('unreachable', 'warn') == 1 and h.logged('answers again', 'info') == 1
    counts = h.poller.counts()
    assert counts['outages'] == 1 and counts['errors'] >= 3
    if mode == 'refuse':
        assert h.logged("session changed ('3fa9c1' -> '1893220') but") == 1


def test_poller_counts_garbage(recording: tuple[np.ndarray, np.ndarray]) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: len(h.sink.gyro) > 0, 'the first samples')
        standin.garbage_once('text')
        await h.until(lambda: h.poller.counts()['bad_answers'] == 1, 'the first bad answer')
        standin.garbage_once('schema')
        await h.until(lambda: h.poller.counts()['bad_answers'] == 2, 'the second bad answer')
        await h.until(all_in(h, acc, gyr), 'every sample')

    h = run_poller(standin, scenario)
    check_samples(h.sink.accel, acc, standin.events)
    check_samples(h.sink.gyro, gyr, standin.events)
    assert h.logged('bad answer', 'warn') == 2 and h.logged('/get: answer not valid JSON') == 1
    assert h.logged("/get: status: 'measuring'") == 1
    assert h.sink.restarts == [] and h.poller.counts()['errors'] == 0


def test_poller_wrong_experiment_is_an_error_it_survives() -> None:
    config = copy.deepcopy(config_from_experiment())
    config['title'] = 'Acceleration (without g)'
    config['inputs'][0]['source'] = 'linear_acceleration'
    acc, gyr = synthetic(1.0)
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST, config=config)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: h.poller.counts()['config_errors'] >= 3, 'three /config reads')
        standin.config = config_from_experiment()  # the user loads the right one
        await h.until(all_in(h, acc, gyr), 'every sample')

    h = run_poller(standin, scenario)
    assert h.logged("'Acceleration (without g)' has no accelerometer input", 'error') == 1
    assert h.logged('config/imu_planar_odom.phyphox', 'error') == 1
    check_samples(h.sink.accel, acc, standin.events)
    assert h.poller.counts()['errors'] == 0


def test_poller_restarts_when_the_experiment_changed(
        recording: tuple[np.ndarray, np.ndarray]) -> None:
    acc, gyr = recording
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)

    async def scenario(h: Harness) -> None:
        await h.until(lambda: len(h.sink.gyro) > len(gyr) // 4, 'a quarter of the samples')
        standin.outage('500')
        await h.until(lambda: h.poller.counts()['errors'] >= 2, 'two failed requests')
        standin.config = dict(standin.config, crc32='0badf00d')
        standin.end_outage()
        await h.until(lambda: len(h.sink.restarts) == 1, 'the restart')
        _, na, ng = h.sink.restarts[0]
        await h.until(all_in(h, acc, gyr, na, ng), 'the buffers from their start')

    h = run_poller(standin, scenario)
    reason, na, ng = h.sink.restarts[0]
    assert len(h.sink.restarts) == 1 and 'experiment changed' in reason and '0badf00d' in reason
    check_samples(h.sink.accel[na:], acc, standin.events)  # taken again from the start
    check_samples(h.sink.gyro[ng:], gyr, standin.events)


def test_standin_reads_both_forms_of_the_query() -> None:
    # Both apps percent-decode the query: "|" and "%7C" mean the same; so does the stand-in.
    import aiohttp
    import yarl
    acc, gyr = synthetic(0.5)
    standin = PhyphoxStandin(acc, gyr, start_system_time=T0_S, speed=FAST)

    async def fetch(url: str) -> list[Any]:
        deadline = asyncio.get_running_loop().time() + 10.0
        while standin.experiment_time() < 0.3:
            assert asyncio.get_running_loop().time() < deadline, 'the stand-in does not run'
            await asyncio.sleep(0.005)
        standin.pause()
        out = []
        async with aiohttp.ClientSession() as http:
            for q in ('accX=0.1|acc_time&acc_time=0.1', 'accX=0.1%7Cacc_time&acc_time=0.1'):
                async with http.get(yarl.URL(f'{url}/get?{q}', encoded=True)) as resp:
                    out.append(json.loads(await resp.read())['buffer'])
        return out

    with standin.running() as url:
        literal, encoded = asyncio.run(fetch(url))
    assert literal == encoded and len(literal['accX']['buffer']) > 5
    assert len(literal['accX']['buffer']) == len(literal['acc_time']['buffer'])
    assert min(literal['acc_time']['buffer']) > 0.1
    assert standin.requests == ['/get?accX=0.1|acc_time&acc_time=0.1',
                                '/get?accX=0.1%7Cacc_time&acc_time=0.1']
