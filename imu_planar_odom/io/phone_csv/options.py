"""The caller's reading options, checked once: format, generic column mapping, units, anchor."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math

from imu_planar_odom.io.errors import OptionError
from imu_planar_odom.io.recording import MAX_STAMP_NS

#: The apps (and the generic mapping) :func:`read_recording` understands; ``'auto'`` detects.
FORMATS: tuple[str, ...] = ('sensorlogger', 'phyphox', 'sensorlog', 'matlab', 'generic')

#: Standard gravity, m/s² per g.
STANDARD_GRAVITY = 9.80665

#: Keys of the generic column mapping: time, accelerometer x/y/z, gyroscope x/y/z.
GENERIC_KEYS: tuple[str, ...] = ('t', 'ax', 'ay', 'az', 'gx', 'gy', 'gz')

#: Accelerometer units of the generic reader -> factor to m/s².
ACCEL_UNITS: Mapping[str, float] = {'m/s2': 1.0, 'm/s^2': 1.0, 'm/s²': 1.0,
                                    'g': STANDARD_GRAVITY}

#: Gyroscope units of the generic reader -> factor to rad/s.
GYRO_UNITS: Mapping[str, float] = {'rad/s': 1.0, 'deg/s': math.pi / 180.0}

#: Time units of the generic reader -> nanoseconds per unit.
TIME_UNITS: Mapping[str, int] = {'s': 1_000_000_000, 'ms': 1_000_000, 'us': 1_000, 'ns': 1}


@dataclass(frozen=True)
class ReadOptions:
    """What :func:`read_recording` was asked (its parameters but ``progress``), checked."""

    fmt: str = 'auto'
    columns: Mapping[str, str] = field(default_factory=dict)
    accel_unit: str = 'm/s2'
    gyro_unit: str = 'rad/s'
    time_unit: str = 's'
    start_time_ns: int | None = None

    def __post_init__(self) -> None:
        """Refuse unknown formats, units and incomplete generic mappings."""
        if self.fmt != 'auto' and self.fmt not in FORMATS:
            raise OptionError(f'unknown format {self.fmt!r}: expected auto or one of {FORMATS}')
        for name, value, table in (('accel_unit', self.accel_unit, ACCEL_UNITS),
                                   ('gyro_unit', self.gyro_unit, GYRO_UNITS),
                                   ('time_unit', self.time_unit, TIME_UNITS)):
            if value not in table:
                raise OptionError(f'unknown {name} {value!r}: expected one of {list(table)}')
        if self.fmt == 'generic':
            missing = [k for k in GENERIC_KEYS if not self.columns.get(k)]
            if missing:
                raise OptionError(f'the generic format needs columns for {missing}: pass '
                                  f'columns mapping {list(GENERIC_KEYS)} to header names')
        unknown = sorted(set(self.columns) - set(GENERIC_KEYS))
        if unknown:
            raise OptionError(f'unknown column keys {unknown}: expected {list(GENERIC_KEYS)}')
        if self.start_time_ns is not None and not 0 <= self.start_time_ns <= MAX_STAMP_NS:
            raise OptionError(f'start_time_ns must be a UTC time from 1970 to 2038-01-19 '
                              f'(0 .. {MAX_STAMP_NS} epoch ns), got {self.start_time_ns}')
