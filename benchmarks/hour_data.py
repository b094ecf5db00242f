"""
The benchmarks' one-hour recording: 360 000 samples at 100 Hz, as a phyphox export and a bag.

The motion is the soak's (:mod:`soak_motion`: drive, stop once a minute). The
phyphox export (``Accelerometer.csv``, ``Gyroscope.csv``, ``meta/``) is written by the
simulator's exporter; the bag is ``csv2bag`` of that export, as a user would make it. Both are
kept in a cache folder (default ``out/bench``) and made again only when missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Minutes of motion after the lead-in rest: 60 min at 100 Hz is 360 300 samples.
MINUTES = 60.0
RATE_HZ = 100.0
#: The gyroscope runs on its own clock, this far behind the accelerometer, ns.
GYRO_LAG_NS = 3_000_000


def hour_export(cache: Path, minutes: float = MINUTES) -> Path:
    """Return the phyphox export folder of the benchmark hour, writing it when missing."""
    from imu_planar_odom.io.phone_export import write_phone_export
    from soak_motion import soak_chunks
    folder = Path(cache) / f'phyphox_{minutes:g}min'
    if folder.is_dir():
        return folder
    parts = list(soak_chunks(minutes, RATE_HZ))
    stamp = np.concatenate([p[0] for p in parts])
    accel = np.concatenate([p[1] for p in parts])
    gyro = np.concatenate([p[2] for p in parts])
    start = int(stamp[0]) - 10_000_000
    write_phone_export('phyphox', folder, start, stamp, accel, stamp + GYRO_LAG_NS, gyro)
    return folder


def hour_bag(cache: Path, minutes: float = MINUTES) -> Path:
    """Return the bag of the benchmark hour (``csv2bag`` of :func:`hour_export`)."""
    from imu_planar_odom.io.convert import csv2bag
    bag = Path(cache) / f'bag_{minutes:g}min'
    if not (bag / 'metadata.yaml').is_file():
        csv2bag([hour_export(cache, minutes)], bag, force=True)
    return bag
