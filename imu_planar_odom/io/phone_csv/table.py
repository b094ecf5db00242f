"""
The phone readers' one CSV reader: the wanted columns of a probed file, with their lines.

:func:`read_columns` reads a file whole: it splits the rows (by counting separators with numpy,
or with the :mod:`csv` module when there are quotes), parses the numeric columns with
:func:`numpy.loadtxt`, and checks a column that fails cell by cell
(:func:`~.cells.check_cells`) to name the bad one. See docs/recordings.md, *Reading*.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
import csv
from dataclasses import dataclass
import io
import re

from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv.cells import (Cell, check_cells, Converter, Number, shown,
                                                UNICODE_MINUS)
from imu_planar_odom.io.phone_csv.dialect import blank, csv_rows, not_utf8, Probe
import numpy as np

#: The longest cell the csv module reads; a file with a longer line is split by the csv module,
#: which refuses such a cell at its line.
FIELD_LIMIT = csv.field_size_limit()

#: An underscore between two digits, which Python's ``float`` and ``int`` read as grouping.
_GROUPING = re.compile(rb'(?<=[0-9])_(?=[0-9])')

#: The UTF-8 byte-order mark, dropped from the start of a file.
_BOM = b'\xef\xbb\xbf'


class ProgressMeter:
    """
    Count the bytes read across files and report them after each file.

    :param total: bytes to read in all, the sum of the file sizes.
    :param callback: called as ``callback(bytes_done, bytes_total)``, or ``None``.
    """

    def __init__(self, total: int, callback: Callable[[int, int], None] | None) -> None:
        self.total = max(int(total), 0)
        self.done = 0
        self._callback = callback

    def advance(self, n: int) -> None:
        """Add ``n`` bytes read and report them."""
        self.done += n
        if self._callback is not None:
            self._callback(min(self.done, self.total), self.total)

    def finish(self) -> None:
        """Report the end: ``(total, total)``."""
        if self._callback is not None:
            self._callback(self.total, self.total)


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
class _Rows:
    """
    The data rows of one file, as the numbers are parsed from them.

    :param text: the rows, one per line (LF; the last may lack it); cells as the file writes
        them (a quoted cell holding a separator, quote or line break stays quoted).
    :param lines: int64, the 1-based line each row starts on in the file.
    :param notes: the last line dropped as cut short, if it was.
    """

    text: bytes
    lines: np.ndarray
    notes: tuple[str, ...]


def _data_text(p: Probe, meter: ProgressMeter | None) -> bytes:
    """
    Return the text of ``p`` from its first data row on: UTF-8, line breaks as LF.

    :raises InputError: the file is not UTF-8 text.
    """
    with p.source.open_bytes() as f:
        data = f.read()
    if meter is not None:
        meter.advance(len(data))
    if not data.isascii():
        try:
            data.decode('utf-8')
        except UnicodeDecodeError as err:
            raise not_utf8(p.source, err) from err
    if data.startswith(_BOM):
        data = data[len(_BOM):]
    if b'\r' in data:
        data = data.replace(b'\r\n', b'\n').replace(b'\r', b'\n')
    pos = 0
    for _ in range(p.first_line - 1):
        pos = data.find(b'\n', pos) + 1
    return data[pos:]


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


def _odd_row(p: Probe, row: list[str], need: int, line: int,
             cut: Callable[[], bool]) -> str | None:
    """
    Check a row whose number of cells is not the header's.

    :param cut: returns True when the row is the file's last and has no line break.
    :returns: the note when the row is a last line cut short (to drop), else None (to keep).
    :raises InputError: too few cells (but for a cut last line), or more non-empty cells than
        the header has columns.
    """
    if len(row) < need:
        if not any('\n' in c for c in row) and cut():
            return (f'dropped the last line ({line}) of {p.label}: it has {len(row)} of {need} '
                    'cells and no line break, so the file was cut short')
        raise _bad_row(p, row, need, line)
    if len(row) > len(p.header) and any(c.strip() for c in row[len(p.header):]):
        raise _bad_row(p, row, need, line)
    return None


def _plain_rows(p: Probe, text: bytes, need: int, final_break: bool) -> _Rows | None:
    """
    Return the rows of a table without quotes, split by counting separators; None if quoted.

    Only lines with another number of separators than the header are looked at one by one:
    blank ones are dropped, the others checked (:func:`_odd_row`).
    """
    width, sep = len(p.header), p.dialect.separator
    raw = np.frombuffer(text, dtype=np.uint8)
    ends = np.flatnonzero(raw == 10)
    broken = text.endswith(b'\n')
    if not broken:
        ends = np.append(ends, len(text))
    starts = np.concatenate([[0], ends[:-1] + 1])
    if b'"' in text or width < 2 or int(np.max(ends - starts)) > FIELD_LIMIT:
        return None
    per_line = np.diff(np.searchsorted(np.flatnonzero(raw == ord(sep)), ends), prepend=0)
    odd = np.flatnonzero(per_line != width - 1).tolist()
    rows = {k: text[starts[k]:ends[k]].decode('utf-8').split(sep) for k in odd}
    keep = np.ones(ends.shape[0], dtype=bool)
    keep[[k for k in odd if blank(rows[k])]] = False
    # The last line that is not blank: only it can be a last line cut short.
    last = int(np.flatnonzero(keep)[-1]) if keep.any() else -1
    notes: list[str] = []
    for k in odd:
        if keep[k]:
            note = _odd_row(p, rows[k], need, p.first_line + k,
                            lambda k=k: not broken and k == last)
            if note is not None:
                notes.append(note)
                keep[k] = False
    kept = np.flatnonzero(keep)
    if final_break and not broken and not notes and kept.size:
        notes.append(_no_break_note(p, p.first_line + int(kept[-1])))
        keep[kept[-1]] = False
        kept = kept[:-1]
    lines = p.first_line + kept.astype(np.int64)
    if kept.shape[0] == keep.shape[0]:
        return _Rows(text, lines, tuple(notes))
    # Runs of consecutive kept lines, each copied whole.
    cut_at = np.flatnonzero(np.diff(kept) != 1)
    firsts = kept[np.r_[0, cut_at + 1]].tolist() if kept.size else []
    lasts = kept[np.r_[cut_at, kept.size - 1]].tolist() if kept.size else []
    body = b''.join(text[starts[a]:ends[b]] + b'\n' for a, b in zip(firsts, lasts))
    return _Rows(body, lines, tuple(notes))


def _no_break_note(p: Probe, line: int) -> str:
    """Return the note on a last line dropped because the file has no final line break."""
    return (f'dropped the last line ({line}) of {p.label}: it has no line break, so the file '
            'was cut short and its last number may be too')


def _quoted(cell: str, sep: str) -> str:
    """Return ``cell`` as a CSV cell: quoted when it holds the separator, a quote or a break."""
    if sep in cell or '"' in cell or '\n' in cell:
        return '"' + cell.replace('"', '""') + '"'
    return cell


def _no_more(records: Iterator[tuple[int, list[str]]]) -> bool:
    """Return True when no record follows (an unreadable one does follow)."""
    try:
        return next(records, None) is None
    except InputError:
        return False


def _csv_module_rows(p: Probe, text: bytes, need: int, final_break: bool) -> _Rows:
    """Return the rows of any table, split by the csv module (quotes, long lines)."""
    sep = p.dialect.separator
    records = csv_rows(io.StringIO(text.decode('utf-8'), newline=''), sep, p.label,
                       p.first_line)
    broken = text.endswith(b'\n')
    rows: list[tuple[int, list[str]]] = []
    notes: list[str] = []
    for line, row in records:
        if len(row) != len(p.header):
            note = _odd_row(p, row, need, line, lambda: not broken and _no_more(records))
            if note is not None:
                notes.append(note)
                break
        rows.append((line, row))
    if final_break and not broken and not notes and rows:
        notes.append(_no_break_note(p, rows.pop()[0]))
    body = ''.join(sep.join(_quoted(c, sep) for c in row) + '\n' for _, row in rows)
    return _Rows(body.encode('utf-8'), np.array([line for line, _ in rows], dtype=np.int64),
                 tuple(notes))


def _empty_cells(sep: str) -> re.Pattern[bytes]:
    """Return the pattern of an empty (or blank) cell in rows separated by ``sep``."""
    s = re.escape(sep.encode())
    blank = b' \t\x0b\x0c'.replace(sep.encode(), b'')
    return re.compile(rb'(?:\A|(?<=[\n' + s + rb']))[' + blank + rb']*(?=[\n' + s + rb'])')


def _parse(p: Probe, rows: _Rows, numbers: Mapping[int, Number],
           direct: bool = False) -> np.ndarray | None:
    """
    Return the ``numbers`` columns parsed by numpy (fields ``c<index>``), None when it fails.

    int64 columns are parsed as float64 when a cell is not an integer (e.g. written ``1.5e9``).

    :param direct: the rows are all the file's lines from :attr:`Probe.first_line` on, so
        numpy may read the file itself (on disk) when the text needs no change.
    """
    text = rows.text
    if p.dialect.decimal_comma:
        text = text.replace(b',', b'.')
    if not text.isascii():
        text = text.replace(UNICODE_MINUS.encode(), b'-')
    if b'_' in text:
        text = _GROUPING.sub(b'', text)
    if any(n.empty_nan for n in numbers.values()):
        text = _empty_cells(p.dialect.separator).sub(
            b'nan', text if text.endswith(b'\n') else text + b'\n')
    # numpy reads a file on disk faster than the same text in memory.
    path = direct and text is rows.text and p.source.member is None
    integers = any(n.integer for n in numbers.values())
    for as_float in ((False, True) if integers else (False,)):
        fields = [(f'c{i}', np.int64 if n.integer and not as_float else np.float64)
                  for i, n in numbers.items()]
        try:
            out = np.loadtxt(str(p.source.path) if path else io.BytesIO(text),
                             delimiter=p.dialect.separator, comments=None, quotechar='"',
                             dtype=fields, usecols=list(numbers), ndmin=1,
                             skiprows=p.first_line - 1 if path else 0,
                             encoding='utf-8-sig' if path else 'utf-8')
        except (ValueError, OverflowError):
            continue
        return out if out.shape == rows.lines.shape else None
    return None


def _cells(p: Probe, rows: _Rows, columns: Iterable[int]) -> dict[int, list[str]]:
    """Return the cells of ``columns`` as the file writes them, one per row."""
    out: dict[int, list[str]] = {i: [] for i in columns}
    reader = csv.reader(io.StringIO(rows.text.decode('utf-8'), newline=''),
                        delimiter=p.dialect.separator, quotechar='"')
    for row in reader:
        for i, cells in out.items():
            cells.append(row[i])
    return out


def _cell(p: Probe, i: int) -> Cell:
    """Return how messages name column ``i`` of ``p``."""
    return Cell(p.label, p.header[i] if i < len(p.header) else f'#{i + 1}',
                p.dialect.decimal_comma)


def read_columns(p: Probe, wanted: Mapping[int, Converter],
                 meter: ProgressMeter | None = None, final_break: bool = False) -> Columns:
    """
    Read the data rows of a probed file and convert the ``wanted`` columns.

    A file whose last line has no line break was cut short when that line lacks cells, or,
    with ``final_break``, whatever it holds (the cut may fall inside its last number): that
    row is dropped and :attr:`Columns.notes` says so. See docs/recordings.md, *Reading*.

    :param p: the file, probed.
    :param wanted: column index -> converter (:data:`~.cells.to_float`,
        :data:`~.cells.to_reading`, :data:`~.cells.to_int`, ..., or a function of the cells);
        checked, and its errors raised, in this order.
    :param meter: progress, or ``None``.
    :param final_break: the app ends every line, the last too, with a line break (Sensor
        Logger, MATLAB; phyphox does not).
    :returns: the converted columns and each row's 1-based line.
    :raises InputError: the file is not UTF-8, a row is too short (but for a cut last line) or
        longer than the header, a cell does not convert, or there is no data row.
    """
    text = _data_text(p, meter)
    need = max(wanted) + 1
    numbers = {i: c for i, c in wanted.items() if isinstance(c, Number)}
    rows = None
    if p.first_line:
        rows = (_plain_rows(p, text, need, final_break)
                or _csv_module_rows(p, text, need, final_break))
    if rows is None or rows.lines.shape[0] == 0:
        raise InputError(p.label, 'no data rows after the header: expected at least one '
                         'sample', p.header_line + 1)
    parsed = _parse(p, rows, numbers, direct=rows.text is text) if numbers else None
    del text
    cells: dict[int, list[str]] = {}
    values: dict[int, np.ndarray] = {}
    for i, convert in wanted.items():
        got = parsed[f'c{i}'] if parsed is not None and i in numbers else None
        if isinstance(convert, Number) and got is not None and convert.fits(got):
            values[i] = convert.finish(got)
            continue
        cells = cells or _cells(p, rows, wanted)
        lines = rows.lines.tolist()
        if not isinstance(convert, Number):
            values[i] = convert(cells[i], lines, _cell(p, i))
            continue
        check_cells(convert, cells[i], lines, _cell(p, i))
        if got is not None:
            values[i] = convert.finish(got)
    if numbers and parsed is None:
        raise InputError(p.label, 'unreadable numbers: numpy could not parse the cells, but no '
                         'cell is refused one by one; expected the numbers of a phone export',
                         p.first_line)
    return Columns(values=values, lines=rows.lines, notes=rows.notes)
