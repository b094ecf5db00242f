"""
Low-level CSV reading for the phone readers: dialect, header, numbers and 1-based line numbers.

A file is first *probed* (:func:`probe`): its separator (comma, semicolon or tab) is guessed from
the header line, the decimal mark (point or comma) from the first data row, and the header and
first data row are kept. :func:`read_columns` then reads a plain numeric table with numpy's C
parser in blocks (:mod:`~imu_planar_odom.io.phone_csv.fast_table`), and any other file (quoted
cells, blank lines, a bad cell or row) through :mod:`csv` in chunks of :data:`CHUNK_ROWS` rows,
converting only the wanted columns with numpy, so a 10^6-row file holds no per-cell Python
objects beyond one chunk. Every row keeps the physical line it starts on, so messages stay
right through quoted fields, blank lines and CR/LF endings.

Cells are numbers as Python writes them, with the file's decimal mark; a Unicode minus sign
(U+2212, as some locales write it) is read as ``-``. A row with fewer cells than the wanted
columns, or with more non-empty cells than the header has columns (a decimal comma in a
comma-separated file, or a separator inside an unquoted cell), is refused at its line, as is a
header that names a wanted column twice.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
import csv
from dataclasses import dataclass

from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv.fast_table import (Column, iter_plain, NotPlain, PlainTable,
                                                     read_plain)
from imu_planar_odom.io.phone_csv.inputs import Source
import numpy as np

#: Rows converted per numpy call.
CHUNK_ROWS = 1 << 16

#: Bytes (characters, for text) between two progress reports.
PROGRESS_STEP = 1 << 20

#: Separators a phone export may use, in order of preference on a tie.
SEPARATORS = (',', ';', '\t')

#: The Unicode minus sign, read as ``-`` in numbers.
UNICODE_MINUS = '\u2212'

#: Largest magnitude of a sensor reading the readers accept, in the file's unit: a phone
#: measures up to about ±160 m/s² (16 g), ±35 rad/s or ±2000 °/s, so a larger cell is garbage
#: (and would overflow the interpolation and the noise estimate downstream).
MAX_READING = 1e6

#: Characters of a cell, row or header shown in a message before it is cut short.
SHOWN_CHARS = 200


def shown(value: object, limit: int = SHOWN_CHARS) -> str:
    """Return ``repr(value)`` for a message, cut to ``limit`` characters with `` ...``."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 4] + ' ...'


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

    def advance_steps(self, n: int) -> None:
        """Add ``n`` bytes read at once, reporting at every step they pass (a big block)."""
        if self._callback is None:
            self.done += n
            return
        while n > 0:
            k = min(n, max(1, self._next - self.done))
            self.advance(k)
            n -= k

    def rewind(self, done: int) -> None:
        """
        Go back to ``done`` bytes read (a file read again after the fast path gave up).

        The next report still waits for the step after the last one, so reports never go
        backwards.
        """
        self.done = done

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
        found = [i for i, h in enumerate(self.header) if h == name]
        if not found:
            found = [i for i, h in enumerate(self.header) if h.lower() == name.lower()]
        if len(found) == 1:
            return found[0]
        if found:
            raise InputError(self.label, f'column {name!r} ({what}) appears {len(found)} times '
                             f'in the header (columns {[i + 1 for i in found]}): expected it '
                             f'once; headers seen: {shown(list(self.header))}', self.header_line)
        raise InputError(self.label, f'missing column {name!r} ({what}); headers seen: '
                         f'{shown(list(self.header))}', self.header_line)


@dataclass(frozen=True)
class Columns:
    """
    Converted columns of one file.

    :param values: column index -> array of its converted cells, one per data row.
    :param lines: int64, 1-based line each data row starts on.
    :param notes: what the reading dropped, e.g. a last line cut short, for the recording.
    """

    values: Mapping[int, np.ndarray]
    lines: np.ndarray
    notes: tuple[str, ...] = ()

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


def _csv_rows(lines: Iterable[str], sep: str, label: str,
              first_line: int = 1) -> Iterator[tuple[int, list[str]]]:
    """
    Yield ``(start line, cells)`` for every non-blank record of ``lines``.

    :param lines: the text lines, the first being line ``first_line`` of the file.
    :param sep: the separator.
    :param label: the file, for messages.
    :param first_line: the 1-based line number of the first of ``lines``.
    :raises InputError: the csv module cannot read a record (e.g. a cell over its field size
        limit), at the record's line.
    """
    reader = csv.reader(lines, delimiter=sep, quotechar='"')
    prev = 0
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as err:
            raise InputError(label, f'unreadable CSV ({err}): expected the cells of a phone '
                             'export', first_line + reader.line_num - 1) from err
        start = prev + first_line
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


def _undecodable_line(source: Source) -> int | None:
    """Return the 1-based line of ``source`` that is not UTF-8, or None if none is found."""
    line = 0
    with source.open_bytes() as f:
        for chunk in f:
            for part in chunk.splitlines() or [b'']:
                line += 1
                try:
                    part.decode('utf-8')
                except UnicodeDecodeError:
                    return line
    return None


def _not_utf8(source: Source, err: UnicodeDecodeError) -> InputError:
    """Return the InputError for a file that is not UTF-8 text, at its first bad line."""
    byte = err.object[err.start] if err.start < len(err.object) else 0
    return InputError(source.label, f'not UTF-8 text (byte 0x{byte:02x}: {err.reason}): '
                      'expected a CSV export', _undecodable_line(source))


def probe(source: Source) -> Probe:
    """
    Read the header and the first data row of ``source``.

    :raises InputError: the file is empty, is not UTF-8 text, or its CSV is unreadable.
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

            rows = _csv_rows(rest(), sep, source.label, header_line)
            _, header = next(rows)
            first_line, first_row = next(rows, (0, []))
    except UnicodeDecodeError as err:
        raise _not_utf8(source, err) from err
    header = tuple(h.strip().strip('"').strip() for h in header)
    decimal_comma = sep != ',' and any(',' in c for c in first_row)
    return Probe(source=source, header=header, header_line=header_line,
                 dialect=Dialect(sep, decimal_comma), first_row=tuple(first_row),
                 first_line=first_line)


def read_columns(p: Probe, wanted: Mapping[int, Converter],
                 meter: ProgressMeter | None = None, final_break: bool = False) -> Columns:
    """
    Read the data rows of a probed file and convert the ``wanted`` columns.

    A plain numeric table (the usual export) is read by numpy in blocks
    (:mod:`~imu_planar_odom.io.phone_csv.fast_table`); anything else, including every file
    with a bad cell or row, is read row by row with the csv module, which names the file and
    line of the first problem. Both give the same numbers and lines.

    A file whose last line has no line break was cut short when that line lacks cells, or,
    with ``final_break``, whatever it holds (the cut may fall inside its last number): that
    row is dropped and :attr:`Columns.notes` says so.

    :param p: the file, probed.
    :param wanted: column index -> converter (e.g. :func:`to_float`, :func:`to_int`).
    :param meter: progress, or ``None``.
    :param final_break: the app ends every line, the last too, with a line break (Sensor
        Logger, MATLAB; phyphox does not).
    :returns: the converted columns and each row's 1-based line.
    :raises InputError: a row is too short (but for a cut last line) or longer than the
        header, a cell does not convert, or there is no data row.
    """
    fast = _read_plain(p, wanted, meter, final_break)
    if fast is not None:
        return fast
    return _read_rows(p, wanted, meter, final_break)


def _plain_layout(p: Probe, wanted: Mapping[int, Converter], final_break: bool
                  ) -> tuple[PlainTable, tuple[Column, ...]] | None:
    """Return the fast path's table and columns of a file, or None for a converter it lacks."""
    if not wanted or any(convert not in _PLAIN for convert in wanted.values()):
        return None
    columns = tuple(Column(i, *_PLAIN[wanted[i]]) for i in sorted(wanted))
    table = PlainTable(p.dialect.separator, p.dialect.decimal_comma, len(p.header),
                       p.first_line, final_break)
    return table, columns


def iter_columns(p: Probe, wanted: Mapping[int, Converter], meter: ProgressMeter | None = None,
                 final_break: bool = False) -> Iterator[Columns]:
    """
    Yield the converted ``wanted`` columns of a plain numeric table, a block at a time.

    The streaming form of :func:`read_columns` for files too long to hold: only the fast
    path, so the numbers and lines are those :func:`read_columns` gives for the same rows.

    :param p: the file, probed.
    :param wanted: column index -> converter; only the plain ones (:func:`to_float`,
        :func:`to_reading`, :func:`to_int`, ...) stream.
    :param meter: progress, or ``None``.
    :param final_break: as for :func:`read_columns`.
    :raises NotPlain: the file (or a converter) needs the slow path, which is what
        :func:`read_columns` would have taken; it may come after blocks were yielded.
    """
    layout = _plain_layout(p, wanted, final_break)
    if layout is None:
        raise NotPlain
    table, columns = layout
    for values, lines in iter_plain(p.source, table, columns,
                                    meter.advance_steps if meter is not None
                                    else lambda n: None):
        yield Columns(values=values, lines=lines)


def _read_plain(p: Probe, wanted: Mapping[int, Converter], meter: ProgressMeter | None,
                final_break: bool) -> Columns | None:
    """Return the columns read by the fast path, or None (progress rewound) for the slow one."""
    layout = _plain_layout(p, wanted, final_break)
    if layout is None:
        return None
    table, columns = layout
    start = meter.done if meter is not None else 0
    got = read_plain(p.source, table, columns,
                     meter.advance_steps if meter is not None else lambda n: None)
    if got is None:
        if meter is not None:
            meter.rewind(start)
        return None
    values, lines = got
    return Columns(values=values, lines=lines)


def _read_rows(p: Probe, wanted: Mapping[int, Converter], meter: ProgressMeter | None,
               final_break: bool) -> Columns:
    """Read like :func:`read_columns`, row by row with the csv module (the slow path)."""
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

    width = len(p.header)
    last_text = ['']
    notes: list[str] = []

    def track_last(f: Iterable[str]) -> Iterator[str]:
        for text in f:
            last_text[0] = text
            yield text

    def cut_short() -> bool:
        return not last_text[0].endswith(('\n', '\r'))

    try:
        with p.source.open_text() as f:
            records = _csv_rows(track_last(_counted(f, meter)), p.dialect.separator, p.label)
            next(records, None)  # the header, already probed
            for line, row in records:
                if len(row) < need or (len(row) > width and any(c.strip() for c in row[width:])):
                    if len(row) < need and _cut_last(row, records) and cut_short():
                        notes.append(f'dropped the last line ({line}) of {p.label}: it has '
                                     f'{len(row)} of {need} cells and no line break, so the '
                                     'file was cut short')
                        break
                    raise _bad_row(p, row, need, line)
                rows.append(row)
                lines.append(line)
                if len(rows) > CHUNK_ROWS:
                    # Keep the newest row back: it may be a last line cut short.
                    kept = rows.pop(), lines.pop()
                    flush()
                    rows.append(kept[0])
                    lines.append(kept[1])
            else:
                if final_break and rows and cut_short():
                    notes.append(f'dropped the last line ({lines[-1]}) of {p.label}: it has no '
                                 'line break, so the file was cut short and its last number may '
                                 'be too')
                    rows.pop()
                    lines.pop()
    except UnicodeDecodeError as err:
        raise _not_utf8(p.source, err) from err
    if rows or not line_chunks:
        flush()
    all_lines = np.concatenate(line_chunks)
    if all_lines.size == 0:
        raise InputError(p.label, 'no data rows after the header: expected at least one sample',
                         p.header_line + 1)
    return Columns(values={i: np.concatenate(c) for i, c in chunks.items()}, lines=all_lines,
                   notes=tuple(notes))


def _cut_last(row: list[str], records: Iterator[tuple[int, list[str]]]) -> bool:
    """Return True when ``row`` is one line and no record follows it (a cut last line)."""
    if any('\n' in c or '\r' in c for c in row):
        return False  # a quote left open: the rest of the file in one row, not a cut
    try:
        return next(records, None) is None
    except InputError:
        return False


def _bad_row(p: Probe, row: list[str], need: int, line: int) -> InputError:
    """Return the InputError for a row with too few cells, or more than the header has."""
    sep = {'\t': 'tab', ',': 'comma', ';': 'semicolon'}[p.dialect.separator]
    if len(row) < need:
        hint = ''
        if any('\n' in c or '\r' in c for c in row):
            hint = ' (a quote opened on this line is not closed)'
        return InputError(p.label, f'expected at least {need} cells ({list(p.header[:need])}), '
                          f'got {len(row)}{hint}: {shown(row)}', line)
    return InputError(p.label, f'{len(row)} cells, but the header has {len(p.header)} columns: '
                      f'expected one cell per column ({sep} separated; a decimal comma or a '
                      f'stray {sep}?): {shown(row)}', line)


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
            ok = bool(np.isfinite(float(text.replace(UNICODE_MINUS, '-'))))
        except ValueError:
            ok = False
        if not ok:
            what = 'empty' if not raw.strip() else 'non-numeric'
            return InputError(cell.path, f'{what} cell {shown(raw)} in column {cell.column!r}: '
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
        try:
            out = np.array([c.replace(UNICODE_MINUS, '-') for c in texts], dtype=np.float64)
        except ValueError:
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


def _check_readings(out: np.ndarray, cells: list[str], lines: list[int], cell: Cell) -> None:
    """Raise InputError at the first reading beyond ±:data:`MAX_READING` (NaN passes)."""
    big = np.flatnonzero(np.abs(out) > MAX_READING)
    if big.size:
        i = int(big[0])
        raise InputError(cell.path, f'reading {shown(cells[i])} in column {cell.column!r} is '
                         f'beyond ±{MAX_READING:g}: expected a phone sensor reading', lines[i])


def to_reading(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """Convert sensor readings like :func:`to_float`; refuse any beyond ±:data:`MAX_READING`."""
    out = to_float(cells, lines, cell)
    _check_readings(out, cells, lines, cell)
    return out


def to_reading_or_nan(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """Convert sensor readings like :func:`to_float_or_nan`; refuse any beyond the limit."""
    out = to_float_or_nan(cells, lines, cell)
    _check_readings(out, cells, lines, cell)
    return out


def to_int(cells: list[str], lines: list[int], cell: Cell) -> np.ndarray:
    """
    Convert a chunk of cells to int64 exactly; cells written as floats are rounded.

    Epoch nanoseconds do not fit a float64 exactly, so integers are parsed as integers.
    """
    try:
        return np.array(cells, dtype=np.int64)
    except (ValueError, OverflowError):
        values = np.round(to_float(cells, lines, cell))
    big = np.flatnonzero(~(np.abs(values) < 2.0**63))
    if big.size:
        i = int(big[0])
        raise InputError(cell.path, f'cell {shown(cells[i])} in column {cell.column!r} is out of '
                         'range: expected an integer that fits 64 bits (below 9.2e18)', lines[i])
    return values.astype(np.int64)


#: Converters the fast path knows -> (parsed as int64, magnitude limit). Empty cells (the
#: ``_or_nan`` converters' NaN) make numpy fail, so those files take the slow path.
_PLAIN: dict[Converter, tuple[bool, float | None]] = {
    to_float: (False, None), to_float_or_nan: (False, None),
    to_reading: (False, MAX_READING), to_reading_or_nan: (False, MAX_READING),
    to_int: (True, None)}


def read_small(p: Probe, max_rows: int = 10000) -> list[tuple[int, tuple[str, ...]]]:
    """
    Return ``(line, cells)`` of the data rows of a small metadata file.

    :param p: the file, probed.
    :param max_rows: stop after this many rows.
    """
    out: list[tuple[int, tuple[str, ...]]] = []
    try:
        with p.source.open_text() as f:
            records = _csv_rows(f, p.dialect.separator, p.label)
            next(records, None)
            for line, row in records:
                out.append((line, tuple(c.strip() for c in row)))
                if len(out) >= max_rows:
                    break
    except UnicodeDecodeError as err:
        raise _not_utf8(p.source, err) from err
    return out


def parse_number(text: str, decimal_comma: bool) -> float:
    """Return ``text`` as a float, honouring a decimal comma; raise ValueError otherwise."""
    text = text.replace(UNICODE_MINUS, '-')
    return float(text.replace(',', '.') if decimal_comma else text)


def header_summary(probes: Sequence[Probe], limit: int = 8) -> str:
    """Return ``file: [headers]`` for a few probed files, for error messages."""
    parts = [f'{p.label}: {shown(list(p.header[:12]))}' for p in probes[:limit]]
    if len(probes) > limit:
        parts.append(f'... and {len(probes) - limit} more files')
    return '; '.join(parts)
