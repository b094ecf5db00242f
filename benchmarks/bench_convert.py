"""
``csv2bag`` on the one-hour phyphox export against a naive converter, and the CSV reader.

In one run (a shared machine's speed drifts: compare the ratios, not the times):

- the naive converter: the export parsed with the :mod:`csv` module, one
  ``sensor_msgs/msg/Imu`` object per sample, rosbags' ``serialize_cdr`` and ``Writer.write``
  per message (written here, as a user would);
- our ``csv2bag`` (the library function, end to end, writing a bag); both bags must hold the
  same message payloads, byte for byte;
- ``np.loadtxt`` on the same columns of the same CSV files against our CSV reader
  (:func:`~imu_planar_odom.io.phone_csv.table.read_columns` with the phyphox converters);
- the peak resident memory of ``csv2bag`` of the one-hour export in a fresh process.

Each time is the best of :data:`RUNS` rounds, the contenders of a ratio interleaved
(:func:`timing.best_interleaved`). Exits with 1 when a goal is missed. Run with
``.venv/bin/python benchmarks/bench_convert.py`` (the export is cached in ``out/bench``).
"""

from __future__ import annotations

import csv
from pathlib import Path
import shutil
import subprocess
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hour_data import hour_export  # noqa: E402
from imu_planar_odom.io.bag_writer import OFFERED_QOS, TYPESTORE  # noqa: E402
from imu_planar_odom.io.convert import csv2bag  # noqa: E402
from imu_planar_odom.io.noise import estimate_rest_covariance  # noqa: E402
from imu_planar_odom.io.phone_csv.cells import to_float, to_reading  # noqa: E402
from imu_planar_odom.io.phone_csv.dialect import probe  # noqa: E402
from imu_planar_odom.io.phone_csv.inputs import expand_inputs  # noqa: E402
from imu_planar_odom.io.phone_csv.table import read_columns  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # noqa: E402
from timing import best_interleaved  # noqa: E402

CACHE = Path('out/bench')
RUNS = 3
#: Goals: csv2bag / naive converter, CSV reader / np.loadtxt, and csv2bag's peak resident
#: memory on the one-hour export, MB.
GOAL_CONVERT = 0.5
GOAL_READER = 2.0
GOAL_MEMORY_MB = 250.0
IMU = 'sensor_msgs/msg/Imu'

#: Peak RSS of one csv2bag run, kB: VmHWM of the process (ru_maxrss would include the
#: parent's, which a child keeps across fork and exec), and of the imports alone.
_RSS_SCRIPT = """
import re, sys
from pathlib import Path
from imu_planar_odom.io.convert import csv2bag

def hwm():
    return int(re.search(r'VmHWM:\\s+(\\d+)', Path('/proc/self/status').read_text())[1])

base = hwm()
csv2bag([Path(sys.argv[1])], Path(sys.argv[2]), force=True)
print(base, hwm())
"""


def _read_phyphox_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Return (time s, (N, 3) values) of a phyphox sensor file, parsed with the csv module."""
    t: list[float] = []
    xyz: list[list[float]] = []
    with path.open(newline='', encoding='utf-8-sig') as f:
        rows = csv.reader(f)
        next(rows)
        for row in rows:
            t.append(float(row[0]))
            xyz.append([float(row[1]), float(row[2]), float(row[3])])
    return np.array(t), np.array(xyz)


def _anchor_ns(meta: Path) -> int:
    """Return time 0 of a phyphox export from meta/time.csv (the first START event)."""
    with meta.open(newline='', encoding='utf-8-sig') as f:
        rows = csv.reader(f)
        next(rows)
        for row in rows:
            if row[0] == 'START':
                return int(round(float(row[2]) * 1e9)) - int(round(float(row[1]) * 1e9))
    raise ValueError(f'{meta}: no START event')


def naive_convert(export: Path, out: Path) -> int:
    """
    Convert a phyphox export the naive way: csv module, message objects, serialize_cdr.

    The accelerometer is interpolated onto the gyroscope's stamps over their overlap and the
    covariances are the stillest second's, as ``csv2bag`` does, so both bags hold the same
    messages.

    :returns: the number of messages written.
    """
    anchor = _anchor_ns(export / 'meta' / 'time.csv')
    ta, acc = _read_phyphox_csv(export / 'Accelerometer.csv')
    tg, gyr = _read_phyphox_csv(export / 'Gyroscope.csv')
    acc_ns = anchor + np.round(ta * 1e9).astype(np.int64)
    gyr_ns = anchor + np.round(tg * 1e9).astype(np.int64)
    keep = (gyr_ns >= acc_ns[0]) & (gyr_ns <= acc_ns[-1])
    stamps, gyr = gyr_ns[keep], gyr[keep]
    t0 = int(acc_ns[0])
    acc = np.column_stack([np.interp((stamps - t0).astype(np.float64),
                                     (acc_ns - t0).astype(np.float64), acc[:, k])
                           for k in range(3)])
    acov, gcov = estimate_rest_covariance(stamps, acc, gyr)
    types = TYPESTORE.types
    ocov = np.zeros(9)
    ocov[0] = -1.0
    if out.exists():
        shutil.rmtree(out)
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/imu', IMU, typestore=TYPESTORE,
                                     offered_qos_profiles=[OFFERED_QOS])
        for stamp, a, g in zip(stamps.tolist(), acc.tolist(), gyr.tolist()):
            sec, nanosec = divmod(stamp, 1_000_000_000)
            msg = types[IMU](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                    frame_id='imu_link'),
                orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=0.0),
                orientation_covariance=ocov,
                angular_velocity=types['geometry_msgs/msg/Vector3'](x=g[0], y=g[1], z=g[2]),
                angular_velocity_covariance=gcov.reshape(9),
                linear_acceleration=types['geometry_msgs/msg/Vector3'](x=a[0], y=a[1], z=a[2]),
                linear_acceleration_covariance=acov.reshape(9))
            writer.write(conn, stamp, TYPESTORE.serialize_cdr(msg, IMU))
    return int(stamps.shape[0])


def _payloads(bag: Path) -> list[tuple[int, bytes]]:
    """Return (log time, payload) of every message of a bag, in order."""
    with Reader(bag) as reader:
        return [(t, bytes(raw)) for _, t, raw in reader.messages()]


def _peak_rss_mb(export: Path, out: Path) -> tuple[float, float]:
    """Return (peak RSS after the imports, peak RSS of ``csv2bag`` of ``export``), MB."""
    done = subprocess.run([sys.executable, '-c', _RSS_SCRIPT, str(export), str(out)],
                          check=True, capture_output=True, text=True)
    shutil.rmtree(out)
    base, peak = done.stdout.split()[-2:]
    return int(base) / 1024.0, int(peak) / 1024.0


def _verdict(ok: bool) -> str:
    """Return 'met' or 'MISSED'."""
    return 'met' if ok else 'MISSED'


def main() -> int:
    """Run the benchmarks, print the ratios and return 1 if a goal is missed."""
    export = hour_export(CACHE)
    naive_bag, our_bag = CACHE / 'convert_naive', CACHE / 'convert_csv2bag'
    times = best_interleaved({'naive': lambda: naive_convert(export, naive_bag),
                              'csv2bag': lambda: csv2bag([export], our_bag, force=True)}, RUNS)
    t_naive, t_ours = times['naive'], times['csv2bag']
    same = _payloads(naive_bag) == _payloads(our_bag)
    for bag in (naive_bag, our_bag):
        shutil.rmtree(bag)

    names = ('Accelerometer.csv', 'Gyroscope.csv')
    sources = [s for s in expand_inputs([export]) if s.name in names]
    probes = [probe(s) for s in sources]
    wanted = {0: to_float, 1: to_reading, 2: to_reading, 3: to_reading}
    times = best_interleaved({
        'loadtxt': lambda: [np.loadtxt(s.path, delimiter=',', skiprows=1, usecols=(0, 1, 2, 3))
                            for s in sources],
        'reader': lambda: [read_columns(p, wanted) for p in probes]}, RUNS)
    t_loadtxt, t_reader = times['loadtxt'], times['reader']
    rows = sum(len(read_columns(p, wanted)) for p in probes)

    base_mb, peak_mb = _peak_rss_mb(export, CACHE / 'convert_rss')

    r_convert, r_reader = t_ours / t_naive, t_reader / t_loadtxt
    print(f'naive converter: {t_naive:.2f} s; csv2bag: {t_ours:.2f} s '
          f'(best of {RUNS}, 1 h phyphox export, {rows // 2} rows per sensor)')
    print(f'csv2bag / naive converter: {r_convert:.2f} (goal <= {GOAL_CONVERT}) '
          f'{_verdict(r_convert <= GOAL_CONVERT)}')
    print(f'message payloads identical to the naive converter: {same}')
    print(f'np.loadtxt: {t_loadtxt:.3f} s; CSV reader: {t_reader:.3f} s ({rows} rows, 4 columns)')
    print(f'CSV reader / np.loadtxt: {r_reader:.2f} (goal <= {GOAL_READER}) '
          f'{_verdict(r_reader <= GOAL_READER)}')
    print(f'csv2bag peak RSS in a fresh process, 1 h export: {peak_mb:.0f} MB (goal <= '
          f'{GOAL_MEMORY_MB:g} MB; {base_mb:.0f} MB of it after the imports) '
          f'{_verdict(peak_mb <= GOAL_MEMORY_MB)}')
    ok = (r_convert <= GOAL_CONVERT and r_reader <= GOAL_READER and same
          and peak_mb <= GOAL_MEMORY_MB)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
