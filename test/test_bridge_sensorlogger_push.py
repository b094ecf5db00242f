"""
Sensor Logger's HTTP push parsed into accelerations with gravity and rates (synthetic pushes).

The pushes of a real recording are checked against the CSV reader in
``test_bridge_sensorlogger_push_real.py``.
"""

from __future__ import annotations

import base64
import json
import math
from typing import Any

from imu_planar_odom.bridge.pipeline import Sample
from imu_planar_odom.bridge.sensorlogger_push import (HOLD_NS, PushBatch, PushError,
                                                      PushParser, read_document)
from imu_planar_odom.io.phone_csv.merge import add_streams, make_stream, Stream
import numpy as np
import pytest

G = 9.80665
T0_NS = 1_751_223_251_305_253_600  # an epoch-ns start, UTC
MS = 1_000_000
BATCH_NS = 200 * MS
CAMERA_FRAME = base64.b64encode(bytes(range(256)) * 8).decode()


def entry(name: str, t: int, x: Any, y: Any, z: Any) -> dict[str, Any]:
    """Return one payload entry as Sensor Logger writes it (``values`` x, y, z)."""
    return {'name': name, 'time': t, 'values': {'x': x, 'y': y, 'z': z}}


def body(payload: list[Any], message_id: int = 0, session: str = 's1',
         device: str = 'phone-1') -> bytes:
    """Return the bytes of one push: UTF-8 JSON."""
    return json.dumps({'messageId': message_id, 'sessionId': session, 'deviceId': device,
                       'payload': payload}).encode()


def parse(parser: PushParser, raw: bytes) -> PushBatch:
    """Check a push body and take it into the parser's session, as the server does."""
    return parser.apply(read_document(raw))


def array(samples: list[Sample]) -> np.ndarray:
    """Return samples as (N, 4) floats, stamps relative to T0_NS (exact below 2**53 ns)."""
    return np.array([(t - T0_NS, x, y, z) for t, x, y, z in samples], dtype=np.float64)


def face_up(n: int, start_ns: int, period_ns: int = 10 * MS) -> list[Sample]:
    """Return n samples of a phone lying face-up, ROS convention, m/s² (tilted slightly)."""
    return [(start_ns + k * period_ns, 0.12 + 0.01 * math.sin(k), -0.31, 9.79 + 0.02 * (k % 3))
            for k in range(n)]


def in_batches(timed: list[tuple[int, dict[str, Any]]],
               batch_ns: int = BATCH_NS) -> list[list[dict[str, Any]]]:
    """Group ``(arrival_ns, entry)`` into the payloads of consecutive batch periods."""
    first = min(t for t, _ in timed)
    out: dict[int, list[dict[str, Any]]] = {}
    for t, e in sorted(timed, key=lambda te: te[0]):
        out.setdefault((t - first) // batch_ns, []).append(e)
    return [out.get(k, []) for k in range(max(out) + 1)]


# --- platform: Android as written, un-standardised iOS flipped (and scaled from g) -------------


def test_android_face_up_auto() -> None:
    acc = face_up(20, T0_NS)
    gyr = [(t + 3 * MS, 0.001, -0.002, 0.5) for t, *_ in acc]
    parser = PushParser()
    assert parser.platform_decision is None
    doc = read_document(body([entry('totalacceleration', *a) for a in acc]
                             + [entry('gyroscope', *w) for w in gyr]))
    assert (doc.message_id, doc.session_id, doc.device_id) == (0, 's1', 'phone-1')
    batch = parser.apply(doc)
    assert parser.platform_decision == 'android' and parser.accel_scale == 1.0
    assert batch.accel == acc and batch.gyro == gyr
    assert batch.foreign == {} and batch.dropped_nonfinite == 0 and batch.unpaired == 0


@pytest.mark.parametrize('unit', ['g', 'm/s2'])
def test_ios_unstandardised_face_up_auto(unit: str) -> None:
    ros = face_up(20, T0_NS)
    factor = 1.0 / G if unit == 'g' else 1.0
    sent = [(t, -x * factor, -y * factor, -z * factor) for t, x, y, z in ros]
    gyr = [(t, 0.01, 0.02, -0.3) for t, *_ in ros]
    parser = PushParser('auto')
    batch = parse(parser, body([entry('totalacceleration', *a) for a in sent]
                               + [entry('gyroscope', *w) for w in gyr]))
    assert parser.platform_decision == 'ios'
    assert parser.accel_scale == (G if unit == 'g' else 1.0)
    np.testing.assert_allclose(array(batch.accel), array(ros), rtol=0, atol=1e-12)
    assert batch.gyro == gyr  # rates are never flipped


def test_upright_portrait_decided_on_y() -> None:
    upright = [(T0_NS + k * 10 * MS, 0.2, 9.7, 0.9) for k in range(10)]
    ios = [(t, -x, -y, -z) for t, x, y, z in upright]
    android = PushParser()
    parse(android, body([entry('totalacceleration', *a) for a in upright]))
    apple = PushParser()
    out = parse(apple, body([entry('totalacceleration', *a) for a in ios]))
    assert (android.platform_decision, apple.platform_decision) == ('android', 'ios')
    assert out.accel == upright


def test_decision_kept_for_the_session_and_reset() -> None:
    parser = PushParser()
    ros = face_up(10, T0_NS)
    ios = [(t, -x / G, -y / G, -z / G) for t, x, y, z in ros]
    parse(parser, body([entry('totalacceleration', *a) for a in ios]))
    assert parser.platform_decision == 'ios'
    # The phone is turned face-down: still the same session, still flipped and scaled.
    down = [(t + BATCH_NS, -x, -y, -z) for t, x, y, z in ios]
    out = parse(parser, body([entry('totalacceleration', *a) for a in down], message_id=1))
    assert parser.platform_decision == 'ios'
    np.testing.assert_allclose([a[3] for a in out.accel], [-a[3] for a in ros], atol=1e-12)
    parser.reset()
    assert parser.platform_decision is None and parser.accel_scale is None
    parse(parser, body([entry('totalacceleration', *a) for a in ros]))
    assert parser.platform_decision == 'android'


def test_explicit_platform() -> None:
    ros = face_up(10, T0_NS)
    ios = [(t, -x, -y, -z) for t, x, y, z in ros]
    android = PushParser('android')
    assert android.platform_decision == 'android'
    assert parse(android, body([entry('totalacceleration', *a) for a in ios])).accel == ios
    apple = PushParser('ios')
    assert apple.platform_decision == 'ios' and apple.accel_scale is None
    assert parse(apple, body([entry('totalacceleration', *a) for a in ios])).accel == ros
    assert apple.accel_scale == 1.0
    apple.reset()
    assert apple.platform_decision == 'ios'
    with pytest.raises(ValueError, match="unknown platform 'windows'"):
        PushParser('windows')


# --- accelerometer + gravity ------------------------------------------------------------------


def linear(t_ns: int) -> tuple[float, float, float]:
    """Return a synthetic linear acceleration at t (m/s², no gravity)."""
    s = (t_ns - T0_NS) * 1e-9
    return 0.3 * math.sin(3 * s), -0.2 * math.cos(2 * s), 0.05 * math.sin(5 * s)


def gravity(t_ns: int) -> tuple[float, float, float]:
    """Return a synthetic gravity at t (m/s²), linear in t so interpolation is exact."""
    s = (t_ns - T0_NS) * 1e-9
    return 0.5 + 0.01 * s, -0.3 - 0.02 * s, 9.78 - 0.001 * s


def accel_gravity_run(accel_lag_ns: int, gravity_lag_ns: int, sign: float = 1.0
                      ) -> tuple[list[PushBatch], Stream, Stream]:
    """
    Push 2 s of accelerometer (stamps 0, 10, ... ms) and gravity (5, 15, ... ms).

    Each sample arrives ``lag`` after its stamp and goes into the batch of its arrival.

    :returns: the parsed batches, and the two streams as the CSV reader would hold them.
    """
    acc_ns = [T0_NS + k * 10 * MS for k in range(200)]
    grav_ns = [T0_NS + 5 * MS + k * 10 * MS for k in range(200)]
    timed = ([(t + accel_lag_ns, entry('accelerometer', t, *(sign * v for v in linear(t))))
              for t in acc_ns]
             + [(t + gravity_lag_ns, entry('gravity', t, *(sign * v for v in gravity(t))))
                for t in grav_ns]
             + [(t, entry('gyroscope', t, 0.0, 0.0, 0.1)) for t in acc_ns])
    parser = PushParser()
    batches = [parse(parser, body(p, message_id=i)) for i, p in enumerate(in_batches(timed))]
    lin = make_stream('accelerometer', 'lin', np.array(acc_ns), np.array(acc_ns),
                      np.array([linear(t) for t in acc_ns]), np.arange(len(acc_ns)), 't', 'ns')
    grav = make_stream('gravity', 'grav', np.array(grav_ns), np.array(grav_ns),
                       np.array([gravity(t) for t in grav_ns]), np.arange(len(grav_ns)), 't',
                       'ns')
    return batches, lin, grav


@pytest.mark.parametrize('accel_lag_ms, gravity_lag_ms',
                         [(0, 0), (0, 30), (30, 0), (2, 150), (250, 0)])
def test_accelerometer_plus_gravity_across_batches(accel_lag_ms: int,
                                                   gravity_lag_ms: int) -> None:
    batches, lin, grav = accel_gravity_run(accel_lag_ms * MS, gravity_lag_ms * MS)
    got = [a for b in batches for a in b.accel]
    expected, _ = add_streams(lin, grav, 'accelerometer')  # the CSV reader's rule
    assert [a[0] for a in got] == expected.stamp_ns.tolist()
    np.testing.assert_allclose(np.array([a[1:] for a in got]), expected.values, rtol=0,
                               atol=1e-12)
    truth = np.array([np.add(linear(t), gravity(t)) for t in expected.stamp_ns])
    np.testing.assert_allclose(expected.values, truth, atol=1e-9)
    # Only the first accelerometer sample (0 ms, before the first gravity sample) lacks gravity.
    assert sum(b.unpaired for b in batches) == 1
    assert all(b.foreign == {} for b in batches)


def test_gravity_of_the_previous_batch_and_waiting_samples() -> None:
    # Accelerometer late by 30 ms: the second batch (arrivals 200-400 ms) holds accelerometer
    # stamps 170-360 ms and gravity 205-395 ms, so its first samples need the first batch's
    # gravity at 195 ms.
    batches, _, _ = accel_gravity_run(30 * MS, 0)
    assert batches[1].accel[0][0] == T0_NS + 170 * MS
    assert len(batches[1].accel) == 20 and batches[1].unpaired == 0
    # Gravity late by 30 ms: the first batch holds accelerometer 0-190 ms but gravity only up to
    # 165 ms, so 170-190 ms wait and come out first in the second batch.
    batches, _, _ = accel_gravity_run(0, 30 * MS)
    assert batches[0].accel[-1][0] == T0_NS + 160 * MS
    assert batches[1].accel[0][0] == T0_NS + 170 * MS


def test_ios_accelerometer_plus_gravity() -> None:
    batches, lin, grav = accel_gravity_run(0, 0, sign=-1.0 / G)
    got = np.array([a[1:] for b in batches for a in b.accel])
    expected, _ = add_streams(lin, grav, 'accelerometer')
    np.testing.assert_allclose(got, expected.values, rtol=0, atol=1e-12)


def test_accelerometer_without_gravity_waits_then_is_dropped() -> None:
    parser = PushParser()
    dropped = 0
    for k in range(15):
        t = T0_NS + k * BATCH_NS
        out = parse(parser, body([entry('accelerometer', t + j * 10 * MS, 0.1, 0.0, 0.0)
                                 for j in range(20)], message_id=k))
        assert out.accel == []
        dropped += out.unpaired
    # Everything older than HOLD_NS behind the newest sample is dropped, the rest waits.
    newest = T0_NS + 15 * BATCH_NS - 10 * MS
    assert dropped == sum(1 for j in range(300) if T0_NS + j * 10 * MS < newest - HOLD_NS)
    assert parser.platform_decision is None


def test_total_acceleration_is_preferred() -> None:
    acc = face_up(20, T0_NS)
    payload = ([entry('totalacceleration', *a) for a in acc]
               + [entry('accelerometer', t, 0.0, 0.0, 0.0) for t, *_ in acc]
               + [entry('gravity', t, 0.0, 0.0, 9.8) for t, *_ in acc])
    parser = PushParser()
    out = parse(parser, body(payload))
    assert out.accel == acc
    assert out.foreign == {'accelerometer': 20, 'gravity': 20}
    # Once the session sends it, a batch with only accelerometer + gravity gives nothing.
    later = [entry('accelerometer', T0_NS + BATCH_NS, 0.0, 0.0, 0.0),
             entry('gravity', T0_NS + BATCH_NS, 0.0, 0.0, 9.8)]
    out = parse(parser, body(later, message_id=1))
    assert out.accel == [] and out.foreign == {'accelerometer': 1, 'gravity': 1}


# --- schema errors, non-finite values, foreign sensors -----------------------------------------


GOOD = {'name': 'gyroscope', 'time': T0_NS, 'values': {'x': 0.1, 'y': 0.2, 'z': 0.3}}


def doc(**top: Any) -> bytes:
    """Return a body with top-level fields replaced (``None`` removes a field)."""
    d: dict[str, Any] = {'messageId': 3, 'sessionId': 's', 'deviceId': 'd', 'payload': [GOOD]}
    for k, v in top.items():
        if v is None:
            del d[k]
        else:
            d[k] = v
    return json.dumps(d).encode()


def with_entry(**fields: Any) -> bytes:
    """Return a body whose second entry is GOOD with fields replaced (``None`` removes one)."""
    e: dict[str, Any] = dict(GOOD)
    for k, v in fields.items():
        if v is None:
            del e[k]
        else:
            e[k] = v
    return doc(payload=[GOOD, e])


def with_values(**values: Any) -> bytes:
    """Return a body whose second entry's values are replaced (``...`` removes an axis)."""
    v = dict(GOOD['values'])
    for k, x in values.items():
        if x is ...:
            del v[k]
        else:
            v[k] = x
    return with_entry(values=v)


ERRORS = [
    (b'', 'body: empty; expected a JSON object'),
    (b'  \n', 'body: empty; expected a JSON object'),
    (b'{"messageId": 1,', 'body: not valid JSON (Expecting property name enclosed in double '
     "quotes at line 1 column 17, near '{\"messageId\": 1,'); expected a JSON object"),
    (b'{"a": \xff}', 'body: not UTF-8 text (invalid start byte at byte 6); expected a JSON '
     'object'),
    (b'[1, 2]', 'body: expected a JSON object, got a list of 2 items'),
    (b'"hello"', "body: expected a JSON object, got 'hello'"),
    (doc(messageId=None), 'messageId: missing; expected an integer'),
    (doc(messageId='3'), "messageId: expected an integer, got '3'"),
    (doc(messageId=True), 'messageId: expected an integer, got true'),
    (doc(messageId=3.0), 'messageId: expected an integer, got 3.0'),
    (doc(sessionId=None), 'sessionId: missing; expected a string'),
    (doc(sessionId=7), 'sessionId: expected a string, got 7'),
    (doc(deviceId=['x']), 'deviceId: expected a string, got a list of 1 item'),
    (doc(payload=None), 'payload: missing; expected a list of sensor entries'),
    (doc(payload={'name': 'x'}), 'payload: expected a list of sensor entries, got an object '
     "with keys ['name']"),
    (doc(payload=[GOOD, 5]), 'payload[1]: expected an object with a name, got 5'),
    (with_entry(name=None), 'payload[1].name: missing; expected a sensor name (string)'),
    (with_entry(name=12), 'payload[1].name: expected a sensor name (string), got 12'),
    (with_entry(time=None), 'payload[1].time: missing; expected an integer (UTC epoch ns)'),
    (with_entry(time=1.751e18), 'payload[1].time: expected an integer (UTC epoch ns), got '
     '1.751e+18'),
    (with_entry(time=str(T0_NS)), 'payload[1].time: expected an integer (UTC epoch ns), got '
     f"'{T0_NS}'"),
    (with_entry(time=False), 'payload[1].time: expected an integer (UTC epoch ns), got false'),
    (with_entry(time=-1), f'payload[1].time: -1 is outside 0..{2**63 - 1}; expected UTC epoch '
     'ns'),
    (with_entry(time=2**64), f'payload[1].time: {2**64} is outside 0..{2**63 - 1}; expected '
     'UTC epoch ns'),
    (with_entry(values=None), 'payload[1].values: missing; expected an object with x, y, z'),
    (with_entry(values=[1, 2, 3]), 'payload[1].values: expected an object with x, y, z, got a '
     'list of 3 items'),
    (with_values(x=...), 'payload[1].values.x: missing; expected a number (rad/s)'),
    (with_values(y='0.2'), "payload[1].values.y: expected a number (rad/s), got '0.2'"),
    (with_values(z=True), 'payload[1].values.z: expected a number (rad/s), got true'),
    (doc(payload=[dict(GOOD, name='accelerometer', values={'x': 1, 'y': {'v': 2}, 'z': 3})]),
     "payload[0].values.y: expected a number (m/s² or g), got an object with keys ['v']"),
    (doc(payload=[dict(GOOD, name='gravity', values={'x': 'a' * 500, 'y': 0, 'z': 0})]),
     "payload[0].values.x: expected a number (m/s² or g), got '" + 'a' * 60 + "'..."),
]


@pytest.mark.parametrize('raw, message', ERRORS)
def test_push_errors(raw: bytes, message: str) -> None:
    parser = PushParser()
    with pytest.raises(PushError) as info:
        parse(parser, raw)
    assert str(info.value) == info.value.message == message
    assert '\n' not in message


def test_an_invalid_batch_leaves_the_state_untouched() -> None:
    parser = PushParser()
    ios = [(t, -x, -y, -z) for t, x, y, z in face_up(10, T0_NS)]
    bad = [entry('totalacceleration', *a) for a in ios] + [entry('gyroscope', 'now', 0, 0, 0)]
    with pytest.raises(PushError, match=r'^payload\[10\]\.time: '):
        parse(parser, body(bad))
    assert parser.platform_decision is None
    parse(parser, body([entry('totalacceleration', *a) for a in face_up(10, T0_NS)]))
    assert parser.platform_decision == 'android'


def test_nonfinite_values_dropped_and_counted() -> None:
    good = [entry('gyroscope', T0_NS + k, 0.1, 0.2, 0.3) for k in range(3)]
    text = body(good).decode()
    # JSON as Python and JavaScript write non-finite numbers (NaN, Infinity; null), and 1e400.
    bad = ['{"name": "gyroscope", "time": 1, "values": {"x": NaN, "y": 0, "z": 0}}',
           '{"name": "totalacceleration", "time": 2, "values": {"x": 0, "y": Infinity, '
           '"z": 0}}',
           '{"name": "accelerometer", "time": 3, "values": {"x": 0, "y": 0, "z": -Infinity}}',
           '{"name": "gravity", "time": 4, "values": {"x": null, "y": 0, "z": 9.8}}',
           '{"name": "gyroscope", "time": 5, "values": {"x": 1e400, "y": 0, "z": 0}}']
    raw = text.replace('"payload": [', '"payload": [' + ', '.join(bad) + ', ').encode()
    out = parse(PushParser(), raw)
    assert out.dropped_nonfinite == 5
    assert out.gyro == [(T0_NS + k, 0.1, 0.2, 0.3) for k in range(3)]
    assert out.accel == [] and out.foreign == {}


def test_foreign_sensors_counted_not_parsed() -> None:
    payload = [
        {'name': 'location', 'time': T0_NS, 'values': {'latitude': 51.5, 'longitude': -0.1,
                                                       'altitude': 20.0, 'speed': 0.0}},
        {'name': 'camera', 'time': T0_NS, 'values': {'frame': CAMERA_FRAME}},
        {'name': 'camera', 'values': 'not an object'},
        {'name': 'battery', 'time': 'whenever', 'values': {'batteryLevel': 0.8}},
        {'name': 'orientation', 'time': T0_NS, 'values': {'qx': 0, 'qy': 0, 'qz': 0, 'qw': 1}},
        {'name': 'gyroscopeuncalibrated', 'time': 1.5, 'values': None},
        {'name': 'Gyroscope', 'time': T0_NS, 'values': {'x': 0.0, 'y': 0.0, 'z': 1.0}},
        entry('totalacceleration', T0_NS, 0.0, 0.0, 9.8),
    ]
    out = parse(PushParser(), body(payload))
    assert out.foreign == {'location': 1, 'camera': 2, 'battery': 1, 'orientation': 1,
                           'gyroscopeuncalibrated': 1}
    assert out.gyro == [(T0_NS, 0.0, 0.0, 1.0)]  # names are matched case-insensitively
    assert out.accel == [(T0_NS, 0.0, 0.0, 9.8)]


def test_empty_payload() -> None:
    parser = PushParser()
    out = parse(parser, body([], message_id=7))
    assert out == PushBatch([], [], {}, 0, 0)
    assert parser.platform_decision is None
