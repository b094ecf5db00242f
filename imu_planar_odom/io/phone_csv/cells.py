"""
How the phone readers' cells become numbers, and the messages of those that do not.

A :class:`Number` says what a numeric column's cells must be; :func:`check_cells` raises at the
first cell that is not, naming its file, line and column. See docs/recordings.md, *Reading*.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

from imu_planar_odom.io.errors import InputError
import numpy as np

#: The Unicode minus sign, read as ``-`` in numbers.
UNICODE_MINUS = '\u2212'

#: Largest magnitude of a sensor reading the readers accept, in the file's unit: a phone
#: measures up to about ±160 m/s² (16 g), ±35 rad/s or ±2000 °/s, so a larger cell is garbage
#: (and would overflow the interpolation and the noise estimate downstream).
MAX_READING = 1e6

#: Characters of a cell, row or header shown in a message before it is cut short.
SHOWN_CHARS = 200

#: Integers (int64) are below this in magnitude.
_INT_LIMIT = 2.0**63


def shown(value: object, limit: int = SHOWN_CHARS) -> str:
    """Return ``repr(value)`` for a message, cut to ``limit`` characters with `` ...``."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 4] + ' ...'


@dataclass(frozen=True)
class Cell:
    """
    Where a column's cells come from, for converters and their messages.

    :param path: how messages name the file.
    :param column: the column's header.
    :param decimal_comma: the file writes numbers with a decimal comma.
    """

    path: str
    column: str
    decimal_comma: bool


@dataclass(frozen=True)
class Number:
    """
    A numeric column: what its cells must be.

    :param integer: int64, exactly (epoch nanoseconds do not fit a float64); a column with a
        cell written as a float is read as floats and rounded.
    :param empty_nan: an empty cell is NaN (else it is refused).
    :param limit: the largest magnitude accepted, in the file's unit, or None.
    """

    integer: bool = False
    empty_nan: bool = False
    limit: float | None = None

    def fits(self, values: np.ndarray) -> bool:
        """Return True when the parsed column passes (every float finite and within bounds)."""
        if values.dtype == np.int64:
            return True
        with np.errstate(invalid='ignore'):
            if self.integer:
                return bool((np.abs(values) < _INT_LIMIT).all())
            if not np.isfinite(values).all():
                return False
            return self.limit is None or not bool((np.abs(values) > self.limit).any())

    def finish(self, values: np.ndarray) -> np.ndarray:
        """Return the parsed column as the reader gets it: int64 or float64."""
        if self.integer and values.dtype != np.int64:
            return np.round(values).astype(np.int64)
        return values


#: Finite float64 cells; the time columns.
to_float = Number()
#: Float64 cells, an empty one NaN (SensorLog writes none for a sensor not yet sampled).
to_float_or_nan = Number(empty_nan=True)
#: Sensor readings: finite float64 cells within ±:data:`MAX_READING`.
to_reading = Number(limit=MAX_READING)
#: Sensor readings, an empty cell NaN.
to_reading_or_nan = Number(empty_nan=True, limit=MAX_READING)
#: Integer cells, int64 exactly (cells written as floats are rounded).
to_int = Number(integer=True)

#: A column's conversion: a :class:`Number`, or a function of the column's cells as the file
#: writes them, ``convert(cells, lines, cell) -> ndarray``, raising InputError at a bad one.
Converter = Number | Callable[[list[str], list[int], Cell], np.ndarray]


def _number(text: str) -> float | None:
    """Return ``text`` as a float (ASCII digits, ``_`` between them), None if it is not one."""
    text = text.strip()
    if not text.isascii():
        return None
    try:
        return float(text)
    except ValueError:
        return None


def check_cells(number: Number, cells: list[str], lines: list[int], cell: Cell) -> None:
    """
    Raise InputError at the first cell of a column that ``number`` refuses.

    First the cells that are not finite numbers (empty ones allowed with ``empty_nan``), then
    those beyond ``limit``, then integers that do not fit 64 bits.

    :param number: what the cells must be.
    :param cells: the column's cells as the file writes them, one per row.
    :param lines: 1-based line of each row.
    :param cell: the file and column, for messages.
    """
    values = []
    for raw, line in zip(cells, lines):
        text = raw.replace(',', '.') if cell.decimal_comma else raw
        text = text.replace(UNICODE_MINUS, '-')
        if number.empty_nan and not text.strip():
            values.append(math.nan)
            continue
        value = _number(text)
        if value is None or not math.isfinite(value):
            what = 'empty' if not raw.strip() else 'non-numeric'
            raise InputError(cell.path, f'{what} cell {shown(raw)} in column {cell.column!r}: '
                             'expected a finite number', line)
        values.append(value)
    for raw, line, value in zip(cells, lines, values):
        if number.limit is not None and abs(value) > number.limit:
            raise InputError(cell.path, f'reading {shown(raw)} in column {cell.column!r} is '
                             f'beyond ±{number.limit:g}: expected a phone sensor reading', line)
        if number.integer and not abs(round(value)) < _INT_LIMIT:
            raise InputError(cell.path, f'cell {shown(raw)} in column {cell.column!r} is out '
                             'of range: expected an integer that fits 64 bits (below 9.2e18)',
                             line)


def parse_number(text: str, decimal_comma: bool) -> float:
    """Return ``text`` as a float, honouring a decimal comma; raise ValueError otherwise."""
    text = text.replace(UNICODE_MINUS, '-')
    return float(text.replace(',', '.') if decimal_comma else text)
