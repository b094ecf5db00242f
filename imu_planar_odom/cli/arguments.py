"""Argument types shared by the command-line tools (phone-export options, times)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from datetime import datetime, timezone
from decimal import Decimal, InvalidOperation

from imu_planar_odom.io.phone_csv.options import ACCEL_UNITS as _ACCEL, FORMATS
from imu_planar_odom.io.phone_csv.options import GYRO_UNITS as _GYRO, TIME_UNITS as _TIME

#: The reader's unit names, as command-line choices.
ACCEL_UNITS = tuple(_ACCEL)
GYRO_UNITS = tuple(_GYRO)
TIME_UNITS = tuple(_TIME)
#: ``--format`` choices.
FORMAT_CHOICES = ('auto', *FORMATS)

_EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)


def parse_columns(text: str) -> dict[str, str]:
    """
    Parse a generic column mapping ``t=COL,ax=COL,...`` into a dict.

    :param text: comma-separated ``key=header`` pairs; header names may contain spaces.
    :returns: key -> header name.
    :raises ValueError: an item without ``=``, an empty key or name, or a repeated key.
    """
    mapping: dict[str, str] = {}
    for item in text.split(','):
        key, sep, name = item.partition('=')
        key, name = key.strip(), name.strip()
        if not sep or not key or not name:
            raise ValueError(f'expected KEY=COLUMN, got {item!r} in {text!r}')
        if key in mapping:
            raise ValueError(f'column key {key!r} given twice in {text!r}')
        mapping[key] = name
    return mapping


def parse_start_time(text: str) -> int:
    """
    Parse ``--start-time`` as UTC epoch nanoseconds.

    :param text: epoch seconds (``1719687296.25``) or ISO 8601 (``2024-06-29T18:54:56.25Z``,
        ``2024-06-29T20:54:56+02:00``; without an offset the time is taken as UTC).
    :returns: UTC epoch ns, exact for up to nanosecond (epoch) or microsecond (ISO) digits.
    :raises ValueError: neither form, or before 1970.
    """
    text = text.strip()
    try:
        seconds: Decimal | None = Decimal(text)
    except InvalidOperation:
        seconds = None
    if seconds is not None:
        if not seconds.is_finite() or seconds < 0:
            raise ValueError(f'start time {text!r}: epoch seconds must be finite and >= 0')
        return int(seconds * 1_000_000_000)
    try:
        dt = datetime.fromisoformat(text)
    except ValueError as err:
        raise ValueError(f'expected epoch seconds or ISO 8601, got {text!r}') from err
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    delta = dt - _EPOCH
    ns = ((delta.days * 86_400 + delta.seconds) * 1_000_000 + delta.microseconds) * 1_000
    if ns < 0:
        raise ValueError(f'start time {text!r} is before 1970-01-01T00:00:00Z')
    return ns


def parse_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None
               ) -> argparse.Namespace | int:
    """Return the parsed ``argv``, or the exit code argparse ended with (0 for ``--help``, 2)."""
    try:
        return parser.parse_args(argv)
    except SystemExit as err:
        return err.code if isinstance(err.code, int) else 2


def argtype(parse: Callable[[str], object], name: str) -> Callable[[str], object]:
    """Wrap ``parse`` so argparse shows its ValueError message instead of a generic one."""
    def convert(text: str) -> object:
        try:
            return parse(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from err
    convert.__name__ = name
    return convert
