"""
The fast path of :func:`~imu_planar_odom.io.phone_csv.table.read_columns`: plain numeric tables.

A phone export is almost always a plain table: one row per line, every cell a number, no
quotes, no blank lines. Such a file is checked in blocks of :data:`BLOCK_BYTES` (cut at line
breaks) and parsed by numpy's C parser (:func:`numpy.loadtxt`, whose float parser is CPython's
correctly rounded ``PyOS_string_to_double``, as ``float()`` is): straight from the file when
it is on disk with a decimal point (numpy reads it in chunks of its own), else block by block
(zip members, decimal commas). Reading holds one block of text at a time and no per-cell
Python objects.

The fast path only answers when its result is the slow path's: every block must have exactly
one row per line break (trailing blank lines at the end are dropped, as the slow path skips
them), as many separators as the rows have columns (the wanted columns run
to the last one, so no row is longer or shorter than the header), no quote, NUL byte or
Unicode minus, no lone CR, no line anywhere near the csv module's field size limit, and every
cell must convert (floats finite, readings within their limit). Anything else returns
``None`` and the caller reads the file again with the csv module, row by row, which finds
the first bad cell or row and names its file and line. A test checks both paths give the
same numbers and line numbers on varied exports.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
import io
from typing import BinaryIO

from imu_planar_odom.io.phone_csv.inputs import Source
import numpy as np

#: Bytes of text parsed per numpy call.
BLOCK_BYTES = 1 << 20

#: A line break must occur in every aligned window of this many bytes: a longer line could
#: hold a cell over the csv module's field size limit (131072 characters), which the slow
#: path refuses.
MAX_LINE_WINDOW = 1 << 16

#: The UTF-8 byte-order mark that the ``utf-8-sig`` text reading drops.
_BOM = b'\xef\xbb\xbf'

#: The lead byte of the Unicode minus sign in UTF-8 (e2 88 92): the slow path reads the sign
#: as ``-``, loadtxt does not. Searching one byte is much faster than three.
_MINUS_LEAD = b'\xe2'


@dataclass(frozen=True)
class PlainTable:
    """
    What the fast path needs to know about a probed file.

    :param separator: the cell separator: comma, semicolon or tab.
    :param decimal_comma: numbers use a decimal comma (the separator is then not a comma).
    :param width: the number of header columns.
    :param first_line: 1-based physical line of the first data row.
    :param final_break: a last line without a line break is a cut (the slow path drops it).
    """

    separator: str
    decimal_comma: bool
    width: int
    first_line: int
    final_break: bool


@dataclass(frozen=True)
class Column:
    """
    One wanted column for the fast path.

    :param index: 0-based column index.
    :param integer: parse as int64 (else float64).
    :param limit: refuse (return None) when a float's magnitude exceeds it; None for no limit.
    """

    index: int
    integer: bool
    limit: float | None


def _blocks(f: BinaryIO, advance: Callable[[int], None]) -> Iterator[bytes]:
    """Yield the bytes of ``f`` in blocks of :data:`BLOCK_BYTES`, reporting each."""
    while True:
        block = f.read(BLOCK_BYTES)
        if not block:
            return
        advance(len(block))
        yield block


def _lines_before(first: bytes, blocks: Iterator[bytes], skip: int) -> bytes | None:
    """
    Drop ``skip`` physical lines (the header and blank lines); return the bytes after them.

    :returns: the rest of the block they end in, or None when they hold a lone CR (a line
        break the count by LF would miss) or the file ends first.
    """
    buf = first
    pos = 0
    for _ in range(skip):
        while (end := buf.find(b'\n', pos)) < 0:
            more = next(blocks, None)
            if more is None:
                return None
            buf += more
        pos = end + 1
    if buf[:pos].count(b'\r') != buf[:pos].count(b'\r\n'):
        return None
    return buf[pos:]


def _long_line(piece: bytes) -> bool:
    """Return True when some aligned :data:`MAX_LINE_WINDOW` of ``piece`` has no line break."""
    w = MAX_LINE_WINDOW
    return any(piece.find(b'\n', lo, lo + w) < 0 for lo in range(0, len(piece) - w + 1, w))


def _dtype(columns: tuple[Column, ...]) -> np.dtype:
    """Return the structured dtype of one parsed row."""
    return np.dtype([(f'c{c.index}', np.int64 if c.integer else np.float64) for c in columns])


class NotPlain(Exception):
    """The file is not a plain table: the slow path must read it."""


def _plain(piece: bytes, table: PlainTable) -> tuple[bytes, int]:
    """
    Return ``piece`` (whole lines, the last maybe unbroken) ready for numpy, and its rows.

    CR LF becomes LF and a decimal comma a point.

    :raises NotPlain: a quote, NUL, non-ASCII lead byte of the Unicode minus, lone CR, a row
        of another width, a blank line (counted as a row of no separators) or a long line.
    """
    if b'"' in piece or b'\x00' in piece or _MINUS_LEAD in piece:
        raise NotPlain
    if b'\r' in piece:
        if piece.count(b'\r') != piece.count(b'\r\n'):
            raise NotPlain
        piece = piece.replace(b'\r\n', b'\n')
    if table.decimal_comma:
        piece = piece.replace(b',', b'.')
    raw = np.frombuffer(piece, dtype=np.uint8)
    rows = int(np.count_nonzero(raw == 10)) + (0 if piece.endswith(b'\n') else 1)
    seps = int(np.count_nonzero(raw == ord(table.separator)))
    if seps != rows * (table.width - 1) or _long_line(piece):
        raise NotPlain
    return piece, rows


def _pieces(f: BinaryIO, table: PlainTable, advance: Callable[[int], None]
            ) -> Iterator[tuple[bytes, int]]:
    """
    Yield the data of ``f`` in checked pieces of whole lines, with their row counts.

    :raises NotPlain: the file is not a plain table (see :func:`_plain`).
    """
    blocks = _blocks(f, advance)
    first = next(blocks, b'')
    if first.startswith(_BOM):
        first = first[len(_BOM):]
    carry = _lines_before(first, blocks, table.first_line - 1)
    if carry is None:
        raise NotPlain
    # The newest complete lines wait for the next block: the last ones may be followed
    # only by blank lines, which the slow path skips.
    pending = b''
    for block in blocks:
        buf = carry + block
        cut = buf.rfind(b'\n') + 1
        if cut == 0:
            carry = buf
            continue
        if pending:
            yield _plain(pending, table)
        pending, carry = buf[:cut], buf[cut:]
    last = _last_piece(pending + carry, table.final_break)
    if last is None:
        raise NotPlain
    if last:
        yield _plain(last, table)


def _load(text: io.BytesIO | str, rows: int, table: PlainTable, columns: tuple[Column, ...],
          skip: int = 0) -> np.ndarray:
    """
    Return ``rows`` rows parsed by numpy from a text stream or a file path.

    :raises NotPlain: a cell does not convert, or is not finite or beyond its limit.
    """
    try:
        out = np.loadtxt(text, delimiter=table.separator, comments=None, quotechar=None,
                         dtype=_dtype(columns), usecols=[c.index for c in columns], ndmin=1,
                         skiprows=skip,
                         # A file starts with the BOM that _pieces drops from the first block.
                         encoding='utf-8-sig' if isinstance(text, str) else 'utf-8')
    except (ValueError, UnicodeDecodeError, OverflowError) as err:
        raise NotPlain from err
    if out.shape != (rows,):
        raise NotPlain
    for c in columns:
        if not c.integer:
            v = out[f'c{c.index}']
            if not np.isfinite(v).all() or (c.limit is not None and (np.abs(v) > c.limit).any()):
                raise NotPlain
    return out


def _fits(table: PlainTable, columns: tuple[Column, ...]) -> bool:
    """Return True when the layout is one the fast path reads: the columns run to the last."""
    return table.first_line >= 1 and bool(columns) and table.width >= 1 and \
        max(c.index for c in columns) == table.width - 1


def read_plain(source: Source, table: PlainTable, columns: tuple[Column, ...],
               advance: Callable[[int], None]) -> tuple[dict[int, np.ndarray], np.ndarray] | None:
    """
    Read the wanted columns of a plain table, or return None for the slow path.

    A file on disk with a decimal point is checked block by block first and then parsed by
    numpy straight from the file (the fastest); a zip member or a decimal-comma file is
    parsed block by block as it is checked.

    :param source: the file.
    :param table: its dialect and layout (from the probe).
    :param columns: the wanted columns; they must include the last one.
    :param advance: called with the bytes read, for progress.
    :returns: (column index -> int64 or float64 array, int64 1-based line of each row), or
        None when the file is not a plain table (see the module doc).
    """
    if not _fits(table, columns):
        return None
    direct = source.member is None and not table.decimal_comma
    parts: list[np.ndarray] = []
    try:
        with source.open_bytes() as f:
            if direct:
                n = sum(rows for _, rows in _pieces(f, table, advance))
                if n:
                    parts.append(_load(str(source.path), n, table, columns,
                                       table.first_line - 1))
            else:
                for piece, rows in _pieces(f, table, advance):
                    parts.append(_load(io.BytesIO(piece), rows, table, columns))
    except NotPlain:
        return None
    n = sum(part.shape[0] for part in parts)
    if n == 0:
        return None
    # Column by column, so only one column's copy is made at a time.
    values = {c.index: np.concatenate([part[f'c{c.index}'] for part in parts])
              for c in columns}
    return values, table.first_line + np.arange(n, dtype=np.int64)


def _last_piece(text: bytes, final_break: bool) -> bytes | None:
    """
    Return the last lines of the file without its trailing blank lines, or None.

    None when the last line has no line break and the app ends every line with one (the slow
    path drops that line as cut short), or when the last line holds only blanks.
    """
    if not text.endswith((b'\n', b'\r')):
        tail = text[text.rfind(b'\n') + 1:]
        if final_break or not tail.strip():
            return None
        return text
    body = text.rstrip(b'\r\n')
    end = text[len(body):]
    if end.count(b'\r') != end.count(b'\r\n'):
        return None
    return body + b'\n' if body else b''


def iter_plain(source: Source, table: PlainTable, columns: tuple[Column, ...],
               advance: Callable[[int], None]
               ) -> Iterator[tuple[dict[int, np.ndarray], np.ndarray]]:
    """
    Yield the wanted columns of a plain table one block of text at a time.

    The streaming form of :func:`read_plain`, for readers that must not hold the whole file:
    each block is checked and parsed as it is read, so the file may turn out not to be plain
    after blocks were yielded; the caller then drops what it made of them and reads the file
    with the slow path.

    :param source: the file.
    :param table: its dialect and layout (from the probe).
    :param columns: the wanted columns; they must include the last one.
    :param advance: called with the bytes read, for progress.
    :returns: an iterator of (column index -> int64 or float64 array, int64 1-based line of
        each row), one per block of :data:`BLOCK_BYTES`.
    :raises NotPlain: the file is not a plain table (see the module doc), or has no data row.
    """
    if not _fits(table, columns):
        raise NotPlain
    line = table.first_line
    with source.open_bytes() as f:
        for piece, rows in _pieces(f, table, advance):
            part = _load(io.BytesIO(piece), rows, table, columns)
            yield ({c.index: part[f'c{c.index}'] for c in columns},
                   line + np.arange(rows, dtype=np.int64))
            line += rows
    if line == table.first_line:
        raise NotPlain
