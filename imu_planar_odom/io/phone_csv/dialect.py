"""
A phone export's CSV file: its dialect (separator, decimal mark) and header, read by a probe.

:func:`probe` reads a file's header and first data row; :func:`read_small` reads a small
metadata file whole. See docs/recordings.md, *Reading*.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
import csv
from dataclasses import dataclass

from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv.cells import shown
from imu_planar_odom.io.phone_csv.inputs import Source

#: Separators a phone export may use, in order of preference on a tie.
SEPARATORS = (',', ';', '\t')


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


def blank(row: list[str]) -> bool:
    """Return True for a record without data: no cell, or one blank cell."""
    return not row or (len(row) == 1 and not row[0].strip())


def csv_rows(lines: Iterable[str], sep: str, label: str,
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
        if blank(row):
            continue
        yield start, row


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


def not_utf8(source: Source, err: UnicodeDecodeError) -> InputError:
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

            rows = csv_rows(rest(), sep, source.label, header_line)
            _, header = next(rows)
            first_line, first_row = next(rows, (0, []))
    except UnicodeDecodeError as err:
        raise not_utf8(source, err) from err
    header = tuple(h.strip().strip('"').strip() for h in header)
    decimal_comma = sep != ',' and any(',' in c for c in first_row)
    return Probe(source=source, header=header, header_line=header_line,
                 dialect=Dialect(sep, decimal_comma), first_row=tuple(first_row),
                 first_line=first_line)


def read_small(p: Probe, max_rows: int = 10000) -> list[tuple[int, tuple[str, ...]]]:
    """
    Return ``(line, cells)`` of the data rows of a small metadata file.

    :param p: the file, probed.
    :param max_rows: stop after this many rows.
    """
    out: list[tuple[int, tuple[str, ...]]] = []
    try:
        with p.source.open_text() as f:
            records = csv_rows(f, p.dialect.separator, p.label)
            next(records, None)
            for line, row in records:
                out.append((line, tuple(c.strip() for c in row)))
                if len(out) >= max_rows:
                    break
    except UnicodeDecodeError as err:
        raise not_utf8(p.source, err) from err
    return out


def header_summary(probes: Sequence[Probe], limit: int = 8) -> str:
    """Return ``file: [headers]`` for a few probed files, for error messages."""
    parts = [f'{p.label}: {shown(list(p.header[:12]))}' for p in probes[:limit]]
    if len(probes) > limit:
        parts.append(f'... and {len(probes) - limit} more files')
    return '; '.join(parts)
