"""
Fuzzing of the phone CSV readers through ``csv2bag``: damaged exports convert or are refused.

Hypothesis (derandomized, no example database, no deadline) draws one to three mutations - byte
flips, truncations, row deletions, row duplications and cell swaps - of an export, written to a
temporary folder, and runs ``csv2bag``'s ``main`` on it. The exports are synthetic, always:
phyphox and Sensor Logger folders written by
:func:`~imu_planar_odom.io.phone_export.write_phone_export` (what ``simulate`` writes) and
MATLAB Mobile and SensorLog files written here; and, when ``$IMU_PLANAR_ODOM_REAL_DATA`` is set,
the real recordings of that folder, read in place (they carry no license: only their mutated
copies are written, to the temporary folder, and deleted).

Every input ends in exit 0 and a bag that passes
:func:`test_bad_input_matrix.check_imu_bag`, alone in its output folder, or in exit 2 with one
``error:`` line that names a file or folder of the input (and, with ``:LINE``, a line inside
that file), with nothing left at the output. An exception escaping ``main``, a RuntimeWarning
(which would print on stderr), a traceback or a partial output fails the test.

CI draws :data:`SYNTHETIC_EXAMPLES` and :data:`REAL_EXAMPLES` examples of each export
(derandomized: the same ones every run); ``$IMU_PLANAR_ODOM_FULL_TESTS`` draws the full
set (``benchmarks/full_tests.py``).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import lru_cache
import io
import os
from pathlib import Path
import re
import tempfile
import warnings

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from imu_planar_odom.cli.csv2bag import main as csv2bag_main
from imu_planar_odom.io.phone_export import write_phone_export
import numpy as np
import pytest
from test_bad_input_matrix import check_imu_bag, T0_NS

#: Rows of each synthetic export: 2 s at 100 Hz.
ROWS = 200

#: The real recordings fuzzed: name -> (folder under the real-data root, files or None for the
#: whole folder).
REAL: dict[str, tuple[str, tuple[str, ...] | None]] = {
    'sensorlogger_fullyaw': ('sensorlogger_fullyaw', None),
    'sensorlogger_igor_rec_bom': ('sensorlogger_table_igor/rec_bom', None),
    'phyphox_table_line_auschev': ('phyphox_table_line_auschev', None),
    'phyphox_trobb20_L_path': ('trobb20_L_path', None),
    'phyphox_turntable_gyro_only': ('phyphox_turntable_gyro', ('day_2_cw_10.csv',)),
    'matlab_rectangle_hinterkoerner': ('matlab_rectangle_hinterkoerner', None),
    'matlab_musser_forback': ('matlab_table_musser', ('acceleration_forback.csv',
                                                      'gyroscope_forback.csv')),
}

SYNTHETIC = ('phyphox', 'sensorlogger', 'matlab', 'sensorlog')

#: Skips the real-data tests when the folder is not named.
needs_real_data = pytest.mark.skipif(not os.environ.get('IMU_PLANAR_ODOM_REAL_DATA'),
                                     reason='IMU_PLANAR_ODOM_REAL_DATA is not set')

_ERROR = re.compile(r'^error: (?P<path>[^:]+?)(?::(?P<line>\d+))?: ')

FUZZ = settings(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: Examples per synthetic and per real export: the full set, or CI's sample of it.
FULL = bool(os.environ.get('IMU_PLANAR_ODOM_FULL_TESTS'))
SYNTHETIC_EXAMPLES = 60 if FULL else 15
REAL_EXAMPLES = 25 if FULL else 6


@dataclass(frozen=True)
class Export:
    """
    One recording as bytes: where each file goes and what to pass to ``csv2bag``.

    :param files: relative path -> content.
    :param inputs: relative paths to pass (``'.'`` for the folder itself).
    """

    files: dict[str, bytes]
    inputs: tuple[str, ...]


# --- the exports -----------------------------------------------------------------------------

def _signals(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return stamps (ns), accel (m/s²) and gyro (rad/s): still, then pushed along y."""
    rng = np.random.default_rng(3)
    stamps = T0_NS + 5_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    accel = rng.normal(0.0, 0.01, (n, 3)) + np.array([0.0, 0.0, 9.81])
    accel[n // 2:, 1] += 0.2
    return stamps, accel, rng.normal(0.0, 0.001, (n, 3))


def _folder_files(folder: Path) -> dict[str, bytes]:
    """Return every file below ``folder`` as relative path -> bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob('*')) if p.is_file()}


@lru_cache(maxsize=None)
def synthetic(name: str) -> Export:
    """Return a synthetic export: phyphox, Sensor Logger, MATLAB Mobile or SensorLog."""
    stamps, accel, gyro = _signals(ROWS)
    if name in ('phyphox', 'sensorlogger'):
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp) / name
            write_phone_export(name, folder, T0_NS, stamps, accel, stamps + 2_000_000, gyro)
            return Export(_folder_files(folder), ('.',))
    ms = (stamps // 1_000_000).tolist()
    if name == 'matlab':
        files = {}
        for stem, values in (('acceleration', accel), ('gyroscope', gyro)):
            rows = ''.join(f'{t},{v[0]:.6f},{v[1]:.6f},{v[2]:.6f}\n'
                           for t, v in zip(ms, values.tolist()))
            files[f'{stem}.csv'] = ('timestamp,X,Y,Z\n' + rows).encode()
        return Export(files, ('acceleration.csv', 'gyroscope.csv'))
    header = ('loggingTime(txt),accelerometerTimestamp_sinceReboot(s),'
              'accelerometerAccelerationX(G),accelerometerAccelerationY(G),'
              'accelerometerAccelerationZ(G),gyroTimestamp_sinceReboot(s),gyroRotationX(rad/s),'
              'gyroRotationY(rad/s),gyroRotationZ(rad/s)\n')
    g = -accel / 9.80665
    rows = ''.join(
        f'2023-11-14 22:13:{20 + k / 100:06.3f} +0000,{1000 + k / 100:.3f},{a[0]:.6f},'
        f'{a[1]:.6f},{a[2]:.6f},{1000.002 + k / 100:.3f},{w[0]:.6f},{w[1]:.6f},{w[2]:.6f}\n'
        for k, (a, w) in enumerate(zip(g.tolist(), gyro.tolist())))
    return Export({'log.csv': (header + rows).encode()}, ('log.csv',))


@lru_cache(maxsize=None)
def real(name: str) -> Export:
    """Return a real recording as bytes, read in place; skip when it is absent."""
    root = Path(os.environ['IMU_PLANAR_ODOM_REAL_DATA'])
    folder, names = REAL[name]
    path = root / folder
    if names is None:
        if not path.is_dir():
            pytest.skip(f'{path} is missing')
        return Export(_folder_files(path), ('.',))
    if not all((path / n).is_file() for n in names):
        pytest.skip(f'{path} lacks {names}')
    return Export({n: (path / n).read_bytes() for n in names}, names)


# --- mutations -------------------------------------------------------------------------------

def _separator(data: bytes) -> bytes:
    """Return the separator of a CSV's first line: comma, semicolon or tab."""
    first = data.split(b'\n', 1)[0]
    return max((b',', b';', b'\t'), key=first.count)


def mutate(data: bytes, kind: str, a: int, b: int, c: int) -> bytes:
    """
    Return ``data`` damaged by one mutation; ``a``, ``b`` and ``c`` pick where (taken modulo).

    :param kind: ``'flip'`` (bit ``b % 8`` of byte ``a``), ``'truncate'`` (cut at byte ``a``),
        ``'delete'`` (``1 + b % 5`` rows from row ``a``), ``'duplicate'`` (row ``a``,
        ``1 + b % 3`` more times, at row ``c``) or ``'swap'`` (cells ``b`` and ``c`` of row
        ``a``).
    """
    if not data:
        return data
    if kind == 'flip':
        out = bytearray(data)
        out[a % len(out)] ^= 1 << (b % 8)
        return bytes(out)
    if kind == 'truncate':
        return data[:a % (len(data) + 1)]
    rows = data.splitlines(keepends=True)
    i = a % len(rows)
    if kind == 'delete':
        del rows[i:i + 1 + b % 5]
    elif kind == 'duplicate':
        j = c % (len(rows) + 1)
        rows[j:j] = [rows[i]] * (1 + b % 3)
    else:
        sep = _separator(data)
        body = rows[i].rstrip(b'\r\n')
        cells = body.split(sep)
        x, y = b % len(cells), c % len(cells)
        cells[x], cells[y] = cells[y], cells[x]
        rows[i] = sep.join(cells) + rows[i][len(body):]
    return b''.join(rows)


KINDS = ('flip', 'truncate', 'delete', 'duplicate', 'swap')

#: One to three mutations, each a kind and three position draws.
MUTATIONS = st.lists(st.tuples(st.sampled_from(KINDS), st.integers(0, 2**31),
                               st.integers(0, 2**31), st.integers(0, 2**31)),
                     min_size=1, max_size=3)


# --- one run and its checks --------------------------------------------------------------------

def _line_count(path: Path) -> int:
    """Return the number of lines of a file, as the readers count them (LF, CR, CRLF)."""
    return len(path.read_bytes().splitlines())


def convert_and_check(export: Export, targets: list[tuple[int, list[tuple[str, int, int, int]]]]
                      ) -> str:
    """
    Write ``export`` damaged as ``targets`` say, run ``csv2bag`` and check the outcome.

    :param export: the recording.
    :param targets: (index of the file to damage, its mutations) pairs.
    :returns: ``'ok'`` or the error line.
    """
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / 'export'
        names = sorted(export.files)
        damaged = dict(export.files)
        for index, muts in targets:
            name = names[index % len(names)]
            for kind, a, b, c in muts:
                damaged[name] = mutate(damaged[name], kind, a, b, c)
        for name, data in damaged.items():
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            (root / name).write_bytes(data)
        out_dir = Path(tmp) / 'out'
        out_dir.mkdir()
        out = out_dir / 'bag'
        stdout, stderr = io.StringIO(), io.StringIO()
        argv = [str(root / i) if i != '.' else str(root) for i in export.inputs]
        with warnings.catch_warnings(), contextlib.redirect_stdout(stdout), \
                contextlib.redirect_stderr(stderr):
            warnings.simplefilter('error', RuntimeWarning)
            code = csv2bag_main([*argv, '-o', str(out), '--quiet'])
        err = stderr.getvalue()
        assert 'Traceback' not in err
        if code == 0:
            assert err == '' and stdout.getvalue() == ''
            assert [p.name for p in out_dir.iterdir()] == ['bag']
            check_imu_bag(out)
            return 'ok'
        assert code == 2, (code, err)
        lines = err.splitlines()
        assert len(lines) == 1, err
        m = _ERROR.match(lines[0])
        assert m is not None, lines[0]
        named = Path(m['path'])
        assert named == root or root in named.parents, lines[0]
        if m['line'] is not None:
            assert named.is_file() and 1 <= int(m['line']) <= _line_count(named) + 1, lines[0]
        assert list(out_dir.iterdir()) == [], 'output or staging left behind'
        return lines[0]


@pytest.mark.parametrize('name', SYNTHETIC)
def test_synthetic_exports_convert_as_written(name: str) -> None:
    """Undamaged, every synthetic export converts (so refusals below come from the damage)."""
    assert convert_and_check(synthetic(name), []) == 'ok'


@pytest.mark.parametrize('name', SYNTHETIC)
@settings(FUZZ, max_examples=SYNTHETIC_EXAMPLES)
@given(targets=st.lists(st.tuples(st.integers(0, 20), MUTATIONS), min_size=1, max_size=2))
@pytest.mark.slow
def test_fuzz_synthetic_exports(name: str, targets: list[tuple[int, list]]) -> None:
    """Damaged synthetic exports end in a good bag or in one clean error line."""
    convert_and_check(synthetic(name), targets)


@pytest.mark.realdata
@needs_real_data
@pytest.mark.parametrize('name', sorted(REAL))
def test_real_exports_convert_as_recorded(name: str) -> None:
    """Undamaged, every real recording converts, but the gyroscope-only one, refused."""
    outcome = convert_and_check(real(name), [])
    if name == 'phyphox_turntable_gyro_only':
        assert 'no accelerometer' in outcome
    else:
        assert outcome == 'ok'


@pytest.mark.realdata
@needs_real_data
@pytest.mark.parametrize('name', sorted(REAL))
@settings(FUZZ, max_examples=REAL_EXAMPLES)
@given(targets=st.lists(st.tuples(st.integers(0, 20), MUTATIONS), min_size=1, max_size=2))
@pytest.mark.slow
def test_fuzz_real_exports(name: str, targets: list[tuple[int, list]]) -> None:
    """Damaged real recordings end in a good bag or in one clean error line."""
    convert_and_check(real(name), targets)
