"""
Low-level CSV reading for the phone readers: dialect, header, numbers and 1-based line numbers.

A file is first *probed* (:func:`probe`): its separator (comma, semicolon or tab) is guessed from
the header line, the decimal mark (point or comma) from the first data row, and the header and
first data row are kept. :func:`read_columns` then streams the file through :mod:`csv` in chunks
of :data:`CHUNK_ROWS` rows and converts only the wanted columns with numpy, so a 10^6-row file
holds no per-cell Python objects beyond one chunk. Every row keeps the physical line it starts
on, so messages stay right through quoted fields, blank lines and CR/LF endings.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
import csv
from dataclasses import dataclass

from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv.inputs import Source
import numpy as np

#: Rows converted per numpy call.
CHUNK_ROWS = 1 << 16

#: Bytes (characters, for text) between two progress reports.
PROGRESS_STEP = 1 << 20

#: Separators a phone export may use, in order of preference on a tie.
SEPARATORS = (',', ';', '\t')


class ProgressMeter:
    """
    Count the characters read across files and report them every :data:`PROGRESS_STEP`.

    :param total: bytes to read in all, the sum of the file sizes.
    :param callback: called as ``callback(bytes_done, bytes_total)``, or ``None``.
    """

    def __init__(self, total: int, callback: Callable[[int, int], None] | None) -> None:
        self.total = max(int(total), 0)
        self.done = 0
        self._next = PROGRESS_STEP
        self._callback = callback

    def advance(self, n: int) -> None:
        """Add ``n`` bytes read; report when another step has passed."""
        self.done += n
        if self._callback is not None and self.done >= self._next:
            self._next = self.done + PROGRESS_STEP
            self._callback(min(self.done, self.total), self.total)

    def finish(self) -> None:
        """Report the end: ``(total, total)``."""
        if self._callback is not None:
            self._callback(self.total, self.total)


@dataclass(frozen=True)
class Dialect:
    """
    How one file writes its cells.

    :param separator: comma, semicolon or tab.
    :param decimal_comma: numbers use a decimal comma (``1,5``), as phyphox's
        semicolon/tab-with-decimal-comma exports do.
    """

    separator: str
    decimal_comma: bool


@dataclass(frozen=True)
class Probe:
    """
    The header and first data row of one CSV file.

    :param source: the file.
    :param header: the header cells, stripped of blanks and quotes.
    :param header_line: 1-based line of the header.
    :param dialect: the separator and decimal mark.
    :param first_row: the first data row's cells (empty when the file has only a header).
    :param first_line: 1-based line of the first data row (0 when there is none).
    """

    source: Source
    header: tuple[str, ...]
    header_line: int
    dialect: Dialect
    first_row: tuple[str, ...]
    first_line: int

    @property
    def label(self) -> str:
        """How messages name the file."""
        return self.source.label

    def index(self, name: str, what: str) -> int:
        """
        Return the index of the header cell ``name`` (exact, else case-insensitive).

        :param name: the header cell wanted.
        :param what: what the column holds, for the message, e.g. ``'time (epoch ns)'``.
        :raises InputError: at the header line, listing the headers seen.
        """
        if name in self.header:
            return self.header.index(name)
        lowered = [h.lower() for h in self.header]
        if name.lower() in lowered:
            return lowered.index(name.lower())
        raise InputError(self.label, f'missing column {name!r} ({what}); headers seen: '
                         f'{list(self.header)}', self.header_line)


@dataclass(frozen=True)
class Columns:
    """
    Converted columns of one file.

    :param values: column index -> array of its converted cells, one per data row.
    :param lines: int64, 1-based line each data row starts on.
    """

    values: Mapping[int, np.ndarray]
    lines: np.ndarray

    def __len__(self) -> int:
        """Return the number of data rows."""
        return int(self.lines.shape[0])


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


#: A converter turns one chunk of a column's cells into an array, raising InputError with the
#: line of a bad cell: ``convert(cells, lines, cell) -> ndarray``.
Converter = Callable[[list[str], list[int], Cell], np.ndarray]


def _count_outside_quotes(line: str, sep: str) -> int:
    """Return how often ``sep`` occurs in ``line`` outside double quotes."""
    n = 0
    quoted = False
    for ch in line:
        if ch == '"':
            quoted = not quoted
        elif ch == sep and not quoted:
            n += 1
    return n


def sniff_separator(line: str) -> str:
    """Return the separator used by a header line (``','`` when it has one column)."""
    counts = [_count_outside_quotes(line, s) for s in SEPARATORS]
    best = max(counts)
    return SEPARATORS[counts.index(best)] if best > 0 else ','


def _csv_rows(lines: Iterable[str], sep: str) -> Iterator[tuple[int, list[str]]]:
    """Yield ``(start line, cells)`` for every non-blank record of ``lines``."""
    reader = csv.reader(lines, delimiter=sep, quotechar='"')
    prev = 0
    for row in reader:
        start = prev + 1
        prev = reader.line_num
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        yield start, row


def _counted(f: Iterable[str], meter: ProgressMeter | None) -> Iterator[str]:
    """Yield the lines of ``f``, reporting their length to ``meter``."""
    if meter is None:
        yield from f
        return
    for line in f:
        meter.advance(len(line))
        yield line


def probe(source: Source) -> Probe:
    """
    Read the header and the first data row of ``source``.

    :raises InputError: the file is empty, or is not UTF-8 text.
    """
    try:
        with source.open_text() as f:
            first = ''
            skipped = 0
            for raw in f:
                if raw.strip():
                    first = raw
                    break
                skipped += 1
            if not first:
                raise InputError(source.label, 'empty file: expected a header line and data '
                                 'rows', 1)
            sep = sniff_separator(first)
            header_line = skipped + 1

            def rest() -> Iterator[str]:
                yield first
                yield from f

            rows = _csv_rows(rest(), sep)
            _, header = next(rows)
            first_line, first_row = next(rows, (0, []))
    except UnicodeDecodeError as err:
        raise InputError(source.label, f'not UTF-8 text ({err}): expected a CSV export') from err
    except csv.Error as err:
        raise InputError(source.label, f'unreadable CSV ({err})') from err
    first_line = first_line + header_line - 1 if first_line else 0
    header = tuple(h.strip().strip('"').strip() for h in header)
    decimal_comma = sep != ',' and any(',' in c for c in first_row)
    return Probe(source=source, header=header, header_line=header_line,
                 dialect=Dialect(sep, decimal_comma), first_row=tuple(first_row),
                 first_line=first_line)


def read_columns(p: Probe, wanted: Mapping[int, Converter],
                 meter: ProgressMeter | None = None) -> Columns:
    """
    Read the data rows of a probed file and convert the ``wanted`` columns.

    :param p: the file, probed.
    :param wanted: column index -> converter (e.g. :func:`to_float`, :func:`to_int`).
    :param meter: progress, or ``None``.
    :returns: the converted columns and each row's 1-based line.
    :raises InputError: a row is too short, a cell does not convert, or there is no data row.
    """
    need = max(wanted) + 1 if wanted else 0
    chunks: dict[int, list[np.ndarray]] = {i: [] for i in wanted}
    line_chunks: list[np.ndarray] = []
    rows: list[list[str]] = []
    lines: list[int] = []
    cells = {i: Cell(p.label, p.header[i] if i < len(p.header) else f'#{i + 1}',
                     p.dialect.decimal_comma) for i in wanted}

    def flush() -> None:
        for i, convert in wanted.items():
            chunks[i].append(convert([r[i] for r in rows], lines, cells[i]))
        line_chunks.append(np.asarray(lines, dtype=np.int64))
        rows.clear()
        lines.clear()

    try:
        with p.source.open_text() as f:
            records = _csv_rows(_counted(f, meter), p.dialect.separator)
            next(records, None)  # the header, already probed
            for line, row in records:
                if len(row) < need:
                    raise InputError(p.label, f'expected at least {need} cells '
                                     f'({list(p.header[:need])}), got {len(row)}: {row!r}', line)
                rows.append(row)
                lines.append(line)
                if len(rows) >= CHUNK_ROWS:
                    flush()
    except UnicodeDecodeError as err:
        raise InputError(p.label, f'not UTF-8 text ({err}): expected a CSV export') from err
    except csv.Error as err:
        raise InputError(p.label, f'unreadable CSV ({err})') from err
    if rows or not line_chunks:
        flush()
    all_lines = np.concatenate(line_chunks)
    if all_lines.size == 0:
        raise InputError(p.label, 'no data rows after the header: expected at least one sample',
                         p.header_line + 1)
    return Columns(values={i: np.concatenate(c) for i, c in chunks.items()}, lines=all_lines)


def _numeric_cells(cells: list[str], cell: Cell) -> list[str]:
    """Return the cells with a decimal comma turned into a point when the file uses one."""
    if cell.decimal_comma:
        return [c.replace(',', '.') for c in cells]
    return cells


def _bad_number(cells: list[str], lines: list[int], cell: Cell,
                allow_empty: bool) -> InputError | None:
    """Return an InputError for the first cell of the chunk that is not a finite number."""
    for raw, text, line in zip(cells, _numeric_cells(cells, cell), lines):
        if allow_empty and not text.strip():
            continue
        try:
            ok = bool(np.isfinite(float(text)))
        except ValueError:
            ok = False
        if not ok:
            return InputError(cell.path, f'non-numeric cell {raw!r} in column {cell.column!r}: '
                              'expected a finite number', line)
    return None


def _convert(cells: list[str], lines: list[int], cell: Cell, allow_empty: bool) -> np.ndarray:
    """Convert a chunk of cells to float64, raising InputError at the first bad cell."""
    texts = _numeric_cells(cells, cell)
    n_empty = 0
    if allow_empty:
        n_empty = sum(1 for c in texts if not c.strip())
        if n_empty:
            texts = [c if c.strip() else 'nan' for c in texts]
    try:
        out = np.array(texts, dtype=np.float64)
    except ValueError as err:
        bad = _bad_number(cells, lines, cell, allow_empty)
        if bad is None:
            raise
        raise bad from err
    finite = np.isfinite(out)
    if not finite.all() and (int((~finite).sum()) != n_empty or np.isinf(out).any()):
        bad = _bad_number(cells, lines, cell, allow_empty)
        if bad is not None:
            raise bad
    return out


def to_float(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """Convert a chunk of cells to float64; raise InputError at a non-numeric cell."""
    return _convert(cells, lines, cell, False)


def to_float_or_nan(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """Convert a chunk of cells to float64, empty cells to NaN; raise at a non-numeric cell."""
    return _convert(cells, lines, cell, True)


def to_int(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """
    Convert a chunk of cells to int64 exactly; cells written as floats are rounded.

    Epoch nanoseconds do not fit a float64 exactly, so integers are parsed as integers.
    """
    try:
        return np.array(cells, dtype=np.int64)
    except (ValueError, OverflowError):
        return np.round(to_float(cells, lines, cell)).astype(np.int64)


def read_small(p: Probe, max_rows: int = 10000) -> list[tuple[int, tuple[str, ...]]]:
    """
    Return ``(line, cells)`` of the data rows of a small metadata file.

    :param p: the file, probed.
    :param max_rows: stop after this many rows.
    """
    out: list[tuple[int, tuple[str, ...]]] = []
    with p.source.open_text() as f:
        records = _csv_rows(f, p.dialect.separator)
        next(records, None)
        for line, row in records:
            out.append((line, tuple(c.strip() for c in row)))
            if len(out) >= max_rows:
                break
    return out


def parse_number(text: str, decimal_comma: bool) -> float:
    """Return ``text`` as a float, honouring a decimal comma; raise ValueError otherwise."""
    return float(text.replace(',', '.') if decimal_comma else text)


def header_summary(probes: Sequence[Probe], limit: int = 8) -> str:
    """Return ``file: [headers]`` for a few probed files, for error messages."""
    parts = [f'{p.label}: {list(p.header[:12])}' for p in probes[:limit]]
    if len(probes) > limit:
        parts.append(f'... and {len(probes) - limit} more files')
    return '; '.join(parts)
