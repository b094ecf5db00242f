"""
Sensor Logger's HTTP push of a real recording parsed as the CSV reader reads its export.

The tests build the pushes Sensor Logger would have sent during the recording
``sensorlogger_fullyaw`` (200 ms batches, from its CSV rows) and check that the parser yields
what the CSV reader yields; the recording has no license, so it is read in place from
``$IMU_PLANAR_ODOM_REAL_DATA`` and the tests are skipped when it is unset.
"""

from __future__ import annotations

from collections import Counter
import csv
import json
import os
from pathlib import Path
from typing import Any

from imu_planar_odom.bridge.pipeline import Sample
from imu_planar_odom.bridge.sensorlogger_push import PushParser, read_document
from imu_planar_odom.io.phone_csv import read_recording
from imu_planar_odom.io.phone_csv.dialect import probe
from imu_planar_odom.io.phone_csv.inputs import expand_inputs
from imu_planar_odom.io.phone_csv.merge import add_streams, build_recording, make_stream, Stream
from imu_planar_odom.io.phone_csv.sensorlogger import _read_xyz
from imu_planar_odom.io.phone_csv.table import ProgressMeter
import numpy as np
import pytest
from test_bridge_sensorlogger_push import CAMERA_FRAME, G, in_batches, T0_NS


def real_folder() -> Path:
    """Return the Sensor Logger recording, skipping the test without the real data."""
    root = os.environ.get('IMU_PLANAR_ODOM_REAL_DATA')
    if not root:
        pytest.skip('IMU_PLANAR_ODOM_REAL_DATA is not set')
    path = Path(root) / 'sensorlogger_fullyaw'
    if not path.is_dir():
        pytest.skip(f'{path} is missing')
    return path


def csv_entries(path: Path, name: str) -> list[tuple[int, dict[str, Any]]]:
    """Return ``(time, entry)`` for every row of a Sensor Logger CSV, as its push would send."""
    with path.open(newline='') as f:
        rows = list(csv.DictReader(f))
    return [(int(r['time']), {'name': name, 'time': int(r['time']),
                              'values': {k: float(v) for k, v in r.items()
                                         if k not in ('time', 'seconds_elapsed')}})
            for r in rows]


def push_recording(folder: Path, names: dict[str, str], foreign: bool = True
                   ) -> tuple[list[bytes], Counter[str]]:
    """
    Return the bodies Sensor Logger would have pushed in 200 ms batches, and foreign counts.

    :param names: CSV stem -> push name, e.g. ``{'TotalAcceleration': 'totalacceleration'}``.
    :param foreign: add a location fix and a camera frame (base64) to every batch.
    """
    timed = [te for stem, name in names.items()
             for te in csv_entries(folder / f'{stem}.csv', name)]
    payloads = in_batches(timed)
    if foreign:
        for k, p in enumerate(payloads):
            t = p[0]['time'] if p else T0_NS
            p.insert(k % 3, {'name': 'location', 'time': t,
                             'values': {'latitude': 51.5, 'longitude': -0.12,
                                        'altitude': 11.0, 'bearing': 0.0, 'speed': 0.0}})
            p.append({'name': 'camera', 'time': t, 'values': {'frame': CAMERA_FRAME}})
    counts: Counter[str] = Counter(e['name'] for p in payloads for e in p
                                   if e['name'] in ('location', 'camera', 'orientation'))
    bodies = [json.dumps({'messageId': k, 'sessionId': 'a5f0c1d2', 'deviceId': 'b7b0358a',
                          'payload': p}).encode() for k, p in enumerate(payloads)]
    return bodies, counts


def assert_merges_like(accel: list, gyro: list, rec: object) -> None:
    """Assert the parsed samples, merged as csv2bag merges, are the reader's recording."""
    built = build_recording('sensorlogger', as_stream('accelerometer', accel),
                            as_stream('gyroscope', gyro), 'push', ['push'])
    assert np.array_equal(built.stamp_ns, rec.stamp_ns)
    assert np.array_equal(built.accel, rec.accel)
    assert np.array_equal(built.gyro, rec.gyro)


def reader_stream(path: Path, sensor: str) -> Stream:
    """Return one file as the Sensor Logger reader reads it (before merging)."""
    return _read_xyz(probe(expand_inputs([path])[0]), sensor, ProgressMeter(0, None))


def parse_all(bodies: list[bytes], platform: str = 'auto'
              ) -> tuple[PushParser, list[Sample], list[Sample], Counter[str], int, int]:
    """Parse every body; return the parser, all accel and gyro samples and the counts."""
    parser = PushParser(platform)
    accel: list[Sample] = []
    gyro: list[Sample] = []
    foreign: Counter[str] = Counter()
    nonfinite = unpaired = 0
    for b in bodies:
        out = parser.apply(read_document(b))
        accel += out.accel
        gyro += out.gyro
        foreign.update(out.foreign)
        nonfinite += out.dropped_nonfinite
        unpaired += out.unpaired
    return parser, accel, gyro, foreign, nonfinite, unpaired


def as_stream(sensor: str, samples: list[Sample]) -> Stream:
    """Return parsed samples as a reader's stream."""
    t = np.array([s[0] for s in samples], dtype=np.int64)
    return make_stream(sensor, 'push', t, t, np.array([s[1:] for s in samples]),
                       np.arange(1, t.size + 1), 'time', 'ns')


def assert_stream_equal(samples: list[Sample], stream: Stream) -> None:
    """Check parsed samples against a reader stream: same stamps, same values exactly."""
    assert [s[0] for s in samples] == stream.stamp_ns.tolist()
    assert np.array_equal(np.array([s[1:] for s in samples]), stream.values)


@pytest.mark.realdata
def test_real_total_acceleration_push_equals_the_reader() -> None:
    folder = real_folder()
    bodies, counts = push_recording(folder, {
        'TotalAcceleration': 'totalacceleration', 'Gyroscope': 'gyroscope',
        'Accelerometer': 'accelerometer', 'Gravity': 'gravity', 'Orientation': 'orientation'})
    assert 240 <= len(bodies) <= 260  # 49.7 s in 200 ms batches
    parser, accel, gyro, foreign, nonfinite, unpaired = parse_all(bodies)
    assert parser.platform_decision == 'android'  # Metadata.csv: android, as auto decides
    assert_stream_equal(accel, reader_stream(folder / 'TotalAcceleration.csv', 'accelerometer'))
    assert_stream_equal(gyro, reader_stream(folder / 'Gyroscope.csv', 'gyroscope'))
    n_acc = len(csv_entries(folder / 'Accelerometer.csv', 'a'))
    n_grav = len(csv_entries(folder / 'Gravity.csv', 'g'))
    # The first batch already holds total acceleration: accelerometer and gravity are unused.
    assert foreign == counts + Counter({'accelerometer': n_acc, 'gravity': n_grav})
    assert nonfinite == 0 and unpaired == 0
    # Merged as csv2bag merges: the very recording the reader builds.
    rec = read_recording([folder])
    assert_merges_like(accel, gyro, rec)


@pytest.mark.realdata
def test_real_accelerometer_plus_gravity_push_equals_the_reader() -> None:
    folder = real_folder()
    bodies, _ = push_recording(folder, {'Accelerometer': 'accelerometer', 'Gravity': 'gravity',
                                        'Gyroscope': 'gyroscope'})
    parser, accel, gyro, foreign, nonfinite, unpaired = parse_all(bodies)
    assert parser.platform_decision == 'android'
    lin = reader_stream(folder / 'Accelerometer.csv', 'accelerometer')
    grav = reader_stream(folder / 'Gravity.csv', 'gravity')
    expected, _ = add_streams(lin, grav, 'accelerometer')
    assert_stream_equal(accel, expected)
    assert_stream_equal(gyro, reader_stream(folder / 'Gyroscope.csv', 'gyroscope'))
    assert nonfinite == 0
    # Before the first or (still waiting) after the last gravity sample: the reader drops them
    # too.
    waiting = int(np.count_nonzero(lin.stamp_ns > grav.stamp_ns[-1]))
    assert unpaired + waiting == lin.stamp_ns.size - expected.stamp_ns.size
    files = [folder / f for f in ('Accelerometer.csv', 'Gravity.csv', 'Gyroscope.csv',
                                  'Metadata.csv')]
    rec = read_recording(files)
    assert_merges_like(accel, gyro, rec)


@pytest.mark.realdata
def test_real_recording_as_unstandardised_ios() -> None:
    folder = real_folder()
    bodies, _ = push_recording(folder, {'TotalAcceleration': 'totalacceleration',
                                        'Gyroscope': 'gyroscope'}, foreign=False)
    ios = []
    for b in bodies:
        d = json.loads(b)
        for e in d['payload']:
            if e['name'] == 'totalacceleration':
                e['values'] = {k: -v / G for k, v in e['values'].items()}
        ios.append(json.dumps(d).encode())
    parser, accel, _, _, _, _ = parse_all(ios)
    assert parser.platform_decision == 'ios' and parser.accel_scale == G
    expected = reader_stream(folder / 'TotalAcceleration.csv', 'accelerometer')
    assert [s[0] for s in accel] == expected.stamp_ns.tolist()
    np.testing.assert_allclose(np.array([s[1:] for s in accel]), expected.values, rtol=0,
                               atol=1e-12)
