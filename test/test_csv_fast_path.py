"""
The CSV reader's numpy fast path gives the row-by-row parser's numbers, lines and errors.

:func:`~imu_planar_odom.io.phone_csv.table.read_columns` reads a plain table with numpy
(:mod:`~imu_planar_odom.io.phone_csv.fast_table`) and anything else with the csv module. Here
both paths read the same files: exports in every dialect, number style and line ending, with a
byte-order mark, blank lines and no last line break, cut into small blocks so rows straddle
them. The fast path must answer for the plain ones with the same arrays (bit for bit) and
lines, and decline the others, which then read (or fail, at the same file and line) exactly
as before.
"""

from __future__ import annotations

import os
from pathlib import Path

from imu_planar_odom.io.errors import InputError
from imu_planar_odom.io.phone_csv import fast_table, read_recording, table
from imu_planar_odom.io.phone_csv.inputs import expand_inputs
from imu_planar_odom.io.phone_csv.table import (
    Columns, probe, ProgressMeter, to_float, to_float_or_nan, to_int, to_reading)
from imu_planar_odom.io.phone_export import write_phone_export
import numpy as np
import pytest
from test_cli_csv2bag import write_matlab_export

PHYPHOX = {0: to_float, 1: to_reading, 2: to_reading, 3: to_reading}


@pytest.fixture(autouse=True)
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Parse in 4 KiB blocks, so that a few hundred rows span many blocks."""
    monkeypatch.setattr(fast_table, 'BLOCK_BYTES', 4096)


def number_texts(values: np.ndarray, rng: np.random.Generator) -> list[str]:
    """Return ``values`` written in a random mix of the styles apps and locales use."""
    styles = [repr, lambda v: f'{v:.9E}'.replace('E+0', 'E').replace('E-0', 'E-'),
              lambda v: f'{v:.17g}', lambda v: f'{v:e}', lambda v: f'{v:+.6f}',
              lambda v: f'{v:.3f}', lambda v: f'{v:.10g}', lambda v: f'{v:E}',
              lambda v: f'{v:.0f}.' if abs(v) < 1e15 else repr(v),
              lambda v: (f'{v:.4f}'.replace('0.', '.', 1) if 0 < v < 1 else repr(v))]
    picks = rng.integers(0, len(styles), values.size)
    return [styles[k](float(v)) for k, v in zip(picks, values)]


def write_table(path: Path, header: list[str], columns: list[list[str]], *, sep: str = ',',
                decimal_comma: bool = False, newline: str = '\n', bom: bool = False,
                final_break: bool = True, trailing_blank: int = 0, blank_after_header: int = 0,
                quote_header: bool = True) -> Path:
    """Write a CSV table as the options say and return its path."""
    cells = [[c.replace('.', ',') if decimal_comma else c for c in col] for col in columns]
    head = sep.join(f'"{h}"' if quote_header else h for h in header)
    rows = [sep.join(r) for r in zip(*cells)]
    text = newline.join([head] + [''] * blank_after_header + rows)
    text += newline if final_break else ''
    text += newline * trailing_blank
    path.write_bytes((b'\xef\xbb\xbf' if bom else b'') + text.encode())
    return path


def phyphox_columns(n: int, seed: int) -> list[list[str]]:
    """Return time and three sensor columns of n rows as text, in mixed number styles."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.005, 0.015, n))
    xyz = rng.normal(0.0, 1.0, (3, n)) * 10.0 ** rng.integers(-8, 3, (3, n))
    xyz[:, :3] = [[0.0, -0.0, 1e-300]] * 3
    return [number_texts(t, rng)] + [number_texts(v, rng) for v in xyz]


def both(path: Path, wanted: dict, final_break: bool = False) -> tuple[Columns | None, Columns]:
    """Return (fast path or None, slow path) columns of a file."""
    p = probe(expand_inputs([path])[0])
    return (table._read_plain(p, wanted, None, final_break),
            table._read_rows(p, wanted, None, final_break))


def assert_same(fast: Columns | None, slow: Columns) -> None:
    """Assert the fast path answered with the slow path's arrays, bit for bit, and lines."""
    assert fast is not None, 'the fast path declined a plain table'
    assert sorted(fast.values) == sorted(slow.values)
    for k, v in slow.values.items():
        assert fast.values[k].dtype == v.dtype and fast.values[k].tobytes() == v.tobytes(), k
    assert fast.lines.dtype == slow.lines.dtype and np.array_equal(fast.lines, slow.lines)
    assert fast.notes == slow.notes == ()


def read_error(path: Path, wanted: dict, final_break: bool = False) -> str | None:
    """Return the message of read_columns' error, or None when it reads."""
    p = probe(expand_inputs([path])[0])
    try:
        table.read_columns(p, wanted, None, final_break)
    except InputError as err:
        return str(err)
    return None


@pytest.mark.parametrize('sep,decimal_comma', [(',', False), (';', False), (';', True),
                                               ('\t', False), ('\t', True)])
@pytest.mark.parametrize('newline', ['\n', '\r\n'])
def test_dialects_and_line_endings(tmp_path: Path, sep: str, decimal_comma: bool,
                                   newline: str) -> None:
    """Every phyphox dialect, LF or CRLF: the same floats, bit for bit, and the same lines."""
    seed = len(sep) + 7 * decimal_comma + len(newline)
    variants: list[dict] = [{}, {'bom': True}, {'final_break': False}, {'trailing_blank': 3},
                            {'blank_after_header': 2, 'bom': True},
                            {'quote_header': False, 'trailing_blank': 1}]
    for k, opts in enumerate(variants):
        path = write_table(tmp_path / f't{k}.csv', ['Time (s)', 'X (m/s^2)', 'Y (m/s^2)',
                                                    'Z (m/s^2)'],
                           phyphox_columns(300 + k, seed + k), sep=sep,
                           decimal_comma=decimal_comma, newline=newline, **opts)
        assert_same(*both(path, PHYPHOX))


def test_block_sizes_and_tiny_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Rows cut anywhere by the blocks, and files of one or two rows, read the same."""
    cols = phyphox_columns(200, 3)
    path = write_table(tmp_path / 'a.csv', ['t', 'x', 'y', 'z'], cols, final_break=False)
    for size in (1, 7, 64, 333, 5000, 1 << 20):
        monkeypatch.setattr(fast_table, 'BLOCK_BYTES', size)
        assert_same(*both(path, PHYPHOX))
    for n in (1, 2):
        for final in (True, False):
            small = write_table(tmp_path / f's{n}{final}.csv', ['t', 'x', 'y', 'z'],
                                [c[:n] for c in cols], final_break=final)
            assert_same(*both(small, PHYPHOX))


def test_integer_time_column(tmp_path: Path) -> None:
    """Sensor Logger: epoch ns parsed as int64 exactly, a float column beside it."""
    rng = np.random.default_rng(9)
    ns = 1_719_687_296_123_456_789 + np.cumsum(rng.integers(9_000_000, 11_000_000, 500))
    ns_text = [str(v) if k % 7 else f'+{v}' for k, v in enumerate(ns)]
    cols = [ns_text] + [number_texts(rng.normal(0, 3, 500), rng) for _ in range(4)]
    wanted = {0: to_int, 2: to_reading, 3: to_reading, 4: to_reading}
    path = write_table(tmp_path / 'Gyroscope.csv', ['time', 'seconds_elapsed', 'z', 'y', 'x'],
                       cols, quote_header=False, newline='\r\n')
    fast, slow = both(path, wanted, final_break=True)
    assert_same(fast, slow)
    assert fast is not None and fast.values[0].tolist() == ns.tolist()


def test_float_parsing_is_correctly_rounded(tmp_path: Path) -> None:
    """Hard decimal strings: both paths give what float() gives (round to nearest even)."""
    hard = ['0.1', '2.2250738585072011e-308', '2.2250738585072012e-308', '4.9e-324',
            '1.7976931348623157e308', '9007199254740993', '0.30000000000000004',
            '1.00000000000000011102230246251565404236316680908203125',
            '1.00000000000000011102230246251565404236316680908203124', '123456789012345678e-20',
            '7.038531e-26', '-0', '+.5', '5.', '1E5', '1e+05', '  2.5', '2.5  ']
    n = len(hard)
    path = write_table(tmp_path / 'h.csv', ['t', 'x', 'y', 'z'],
                       [[str(i) for i in range(n)], hard, hard[::-1], ['1'] * n])
    fast, slow = both(path, {0: to_float, 1: to_float, 2: to_float, 3: to_float})
    assert_same(fast, slow)
    assert fast is not None
    assert fast.values[1].tobytes() == np.array([float(h) for h in hard]).tobytes()


DECLINED = {
    'quoted cell': lambda lines: lines.__setitem__(5, lines[5].replace('1.5', '"1.5"', 1)),
    'blank line inside': lambda lines: lines.insert(9, ''),
    'blank line of spaces': lambda lines: lines.insert(9, '   '),
    'unicode minus': lambda lines: lines.__setitem__(12, '0.12,\u22121.5,1.5,1.5'),
    'underscore (float() reads it)': lambda lines: lines.__setitem__(4, '0.04,1_5,1.5,1.5'),
    'trailing separator': lambda lines: lines.__setitem__(7, lines[7] + ','),
    'lone CR line ends': lambda lines: lines.__setitem__(3, lines[3] + '\r' + lines.pop(4)),
    'whitespace last line': lambda lines: lines.append('  '),
}

REFUSED = {
    'non-numeric': (lambda lines: lines.__setitem__(150, '1.5,abc,1.5,1.5'), 151, "'abc'"),
    'empty cell': (lambda lines: lines.__setitem__(150, '1.5,,1.5,1.5'), 151, 'empty cell'),
    'nan': (lambda lines: lines.__setitem__(150, '1.5,nan,1.5,1.5'), 151, "'nan'"),
    'inf': (lambda lines: lines.__setitem__(150, '1.5,1.5,-inf,1.5'), 151, "'-inf'"),
    'beyond the reading limit': (lambda lines: lines.__setitem__(150, '1.5,1.5,1.5,2e6'), 151,
                                 'beyond'),
    'too few cells': (lambda lines: lines.__setitem__(150, '1.5,1.5,1.5'), 151,
                      'expected at least 4 cells'),
    'too many cells': (lambda lines: lines.__setitem__(150, '1.5,1.5,1.5,1.5,9'), 151,
                       '5 cells, but the header has 4 columns'),
    'NUL byte': (lambda lines: lines.__setitem__(150, '1.5,1.5\x00,1.5,1.5'), 151,
                 "non-numeric cell '1.5\\x00'"),
    'semicolons in a row': (lambda lines: lines.__setitem__(150, '1.5;1.5;1.5;1.5'), 151,
                            'expected at least 4 cells'),
}


def plain_lines(n: int = 300) -> list[str]:
    """Return the lines (no breaks) of a plain comma table with header ``t,x,y,z``."""
    return ['t,x,y,z'] + [f'{0.01 * i:.2f},1.5,{-0.25 * i:.3f},9.81' for i in range(n)]


@pytest.mark.parametrize('case', sorted(DECLINED))
def test_not_plain_is_left_to_the_slow_path(tmp_path: Path, case: str) -> None:
    """The fast path declines what only the csv module reads right; the result is the same."""
    lines = plain_lines()
    DECLINED[case](lines)
    path = tmp_path / 'd.csv'
    path.write_text('\n'.join(lines) + '\n', newline='')
    fast, slow = both(path, PHYPHOX)
    assert fast is None
    p = probe(expand_inputs([path])[0])
    got = table.read_columns(p, PHYPHOX)
    assert np.array_equal(got.lines, slow.lines)
    for k in PHYPHOX:
        assert got.values[k].tobytes() == slow.values[k].tobytes()


@pytest.mark.parametrize('case', sorted(REFUSED))
def test_errors_keep_their_file_and_line(tmp_path: Path, case: str) -> None:
    """A bad cell or row past several blocks: the slow path's error, at its file and line."""
    edit, line, text = REFUSED[case]
    lines = plain_lines()
    edit(lines)
    path = tmp_path / 'e.csv'
    path.write_text('\n'.join(lines) + '\n', newline='')
    message = read_error(path, PHYPHOX)
    assert message is not None and message.startswith(f'{path}:{line}: ')
    assert text in message
    p = probe(expand_inputs([path])[0])
    with pytest.raises(InputError) as slow:
        table._read_rows(p, PHYPHOX, None, False)
    assert str(slow.value) == message


def test_cut_last_line_and_final_break(tmp_path: Path) -> None:
    """A last line without a break: kept (phyphox) or dropped with the slow path's note."""
    lines = plain_lines(50)
    path = tmp_path / 'c.csv'
    path.write_text('\n'.join(lines), newline='')
    assert_same(*both(path, PHYPHOX, final_break=False))
    fast, slow = both(path, PHYPHOX, final_break=True)
    assert fast is None and len(slow) == 49 and 'cut short' in slow.notes[0]
    path.write_text('\n'.join(lines[:-1] + ['0.5,1.5']), newline='')
    fast, slow = both(path, PHYPHOX)
    assert fast is None and len(slow) == 49 and 'dropped the last line (51)' in slow.notes[0]


def test_other_converters_and_unused_last_column(tmp_path: Path) -> None:
    """Unknown converters and a last column nobody wants go to the slow path."""
    lines = [f'{r},note' for r in plain_lines(20)]
    path = tmp_path / 'u.csv'
    path.write_text('\n'.join(lines) + '\n', newline='')
    fast, slow = both(path, PHYPHOX)
    assert fast is None and len(slow) == 20
    path.write_text('\n'.join(plain_lines(20)) + '\n', newline='')
    assert both(path, {0: lambda c, li, cell: np.zeros(len(c)), 3: to_float})[0] is None
    assert_same(*both(path, {0: to_float_or_nan, 1: to_float, 2: to_float, 3: to_float}))


def test_progress_after_a_declined_file(tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A file the fast path gives up on half way is counted once, not twice."""
    monkeypatch.setattr(table, 'PROGRESS_STEP', 1000)
    lines = plain_lines(2000)
    lines[1500] = '15.00,"1.5",1.5,9.81'
    path = tmp_path / 'p.csv'
    path.write_text('\n'.join(lines) + '\n', newline='')
    calls: list[tuple[int, int]] = []
    size = path.stat().st_size
    meter = ProgressMeter(size, lambda done, total: calls.append((done, total)))
    p = probe(expand_inputs([path])[0])
    cols = table.read_columns(p, PHYPHOX, meter)
    meter.finish()
    assert len(cols) == 2000 and calls[-1] == (size, size)
    done = [d for d, _ in calls]
    assert done == sorted(done) and max(done) <= size and meter.done <= size + 1


@pytest.mark.parametrize('fmt', ['phyphox', 'sensorlogger', 'matlab'])
def test_recordings_equal_the_slow_reader(tmp_path: Path, fmt: str,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """A whole export read with the fast path equals the csv module's reading of it."""
    rng = np.random.default_rng(len(fmt))
    n = 700
    start = 1_719_687_296_000_000_000
    accel_ns = start + 5_000_000 + np.cumsum(rng.integers(9_500_000, 10_500_000, n))
    gyro_ns = accel_ns + 3_000_000
    accel = rng.normal(0, 0.2, (n, 3)) + [0, 0, 9.81]
    gyro = rng.normal(0, 0.3, (n, 3))
    folder = tmp_path / fmt
    if fmt == 'matlab':
        write_matlab_export(folder, n)
    else:
        write_phone_export(fmt, folder, start, accel_ns, accel, gyro_ns, gyro)
    used: list[bool] = []
    real = fast_table.read_plain

    def spy(*args: object) -> object:
        got = real(*args)
        used.append(got is not None)
        return got
    monkeypatch.setattr(table, 'read_plain', spy)
    fast = read_recording([folder])
    assert used and all(used)
    monkeypatch.setattr(table, '_read_plain', lambda *args: None)
    slow = read_recording([folder])
    assert fast.stamp_ns.tobytes() == slow.stamp_ns.tobytes()
    assert fast.accel.tobytes() == slow.accel.tobytes()
    assert fast.gyro.tobytes() == slow.gyro.tobytes()
    assert (fast.time_base, fast.sources, fast.notes) == (slow.time_base, slow.sources,
                                                          slow.notes)


@pytest.mark.realdata
@pytest.mark.skipif(not os.environ.get('IMU_PLANAR_ODOM_REAL_DATA'),
                    reason='IMU_PLANAR_ODOM_REAL_DATA is not set')
def test_real_recordings_equal_the_slow_reader(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every real CSV file's data columns: the fast path (where it answers) equals the slow."""
    monkeypatch.setattr(fast_table, 'BLOCK_BYTES', 1 << 16)
    root = Path(os.environ['IMU_PLANAR_ODOM_REAL_DATA'])
    answered = 0
    for path in sorted(root.rglob('*.csv')):
        try:
            p = probe(expand_inputs([path])[0])
        except InputError:
            continue
        numeric = [i for i, c in enumerate(p.first_row) if _is_number(c)]
        if not numeric or len(p.header) != len(p.first_row):
            continue
        wanted = {i: to_float for i in numeric}
        fast = table._read_plain(p, wanted, None, False)
        try:
            slow = table._read_rows(p, wanted, None, False)
        except InputError:
            assert fast is None, path
            continue
        if fast is not None:
            assert_same(fast, slow)
            answered += 1
    assert answered > 0


def _is_number(text: str) -> bool:
    """Return True when ``text`` reads as a float."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_zip_members_read_in_blocks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A zipped export (read block by block, not from a path) equals its slow reading."""
    import zipfile
    path = write_table(tmp_path / 'Accelerometer.csv', ['Time (s)', 'X (m/s^2)', 'Y (m/s^2)',
                                                        'Z (m/s^2)'],
                       phyphox_columns(500, 11), newline='\r\n', bom=True, final_break=False)
    archive = tmp_path / 'export.zip'
    with zipfile.ZipFile(archive, 'w', zipfile.ZIP_DEFLATED) as zf:
        zf.write(path, 'rec/Accelerometer.csv')
    loads: list[object] = []
    real = np.loadtxt
    monkeypatch.setattr(fast_table.np, 'loadtxt',
                        lambda text, **kw: loads.append(text) or real(text, **kw))
    assert_same(*both(archive, PHYPHOX))
    assert len(loads) > 3 and not any(isinstance(t, str) for t in loads)
