"""
CSV rows built with numpy: the same text as Python's ``format()``, without a loop per row.

A column becomes a ``(N, width)`` uint8 array holding each cell's ASCII text right-aligned,
padded on the left with NUL bytes; :func:`join_rows` puts columns side by side with commas
and newlines and drops the padding. Cells:

- :func:`int_cells`: ``str(v)`` of int64 values;
- :func:`stamp_cells`: int64 ns as seconds with nine decimals, ``f'{s}.{n:09d}'``;
- :func:`fixed_cells`: ``format(v, '.Nf')`` of float64 values, exactly as Python rounds them
  (correctly, half to even on the exact binary value). The digits come from ``rint(v * 10**N)``,
  which can differ from the exact rounding only when ``v * 10**N`` lies within its own rounding
  error of a half-integer; those cells, non-finite ones and magnitudes of :data:`FAST_LIMIT` or
  more are formatted by Python instead. A test compares the two over random and awkward values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Magnitudes at or above this are formatted by Python (the product v·10^N stays far below
#: 2^53, so its rounding error is tiny against 0.5).
FAST_LIMIT = 1e6
_ZERO, _MINUS, _DOT = ord('0'), ord('-'), ord('.')
_POW10 = 10 ** np.arange(19, dtype=np.int64)


def _digit_count(v: np.ndarray) -> np.ndarray:
    """Return the number of decimal digits of each non-negative int64 (1 for 0)."""
    return np.maximum(np.searchsorted(_POW10, v, side='right'), 1)


def _digits(v: np.ndarray, out: np.ndarray) -> None:
    """Write the ASCII digits of non-negative ``v`` into ``out`` (width, N), zero-filled."""
    # uint32 division is several times faster than int64 where the values fit.
    small = v.shape[0] == 0 or int(v.max()) < 2 ** 32
    rest = v.astype(np.uint32) if small else v
    ten = np.uint32(10) if small else 10
    for k in range(out.shape[0] - 1, -1, -1):
        rest, digit = np.divmod(rest, ten)
        out[k] = digit
    out += _ZERO


def _unsigned_text(mag: np.ndarray, negative: np.ndarray, frac: np.ndarray | None,
                   decimals: int) -> np.ndarray:
    """
    Return the cells ``[-]mag[.frac]`` (frac zero-padded to ``decimals``), right-aligned.

    Built digit position by digit position, each a contiguous row of a (width, N) array (one
    vector operation per position); the result is its transpose, (N, width).
    """
    n = mag.shape[0]
    count = _digit_count(mag)
    int_width = int(count.max(initial=1))
    tail = decimals + 1 if frac is not None else 0
    width = 1 + int_width + tail
    out = np.zeros((width, n), dtype=np.uint8)
    ints = out[1:1 + int_width]
    _digits(mag, ints)
    pad = int_width - count  # leading zeros to blank
    for k in range(int_width - 1):
        ints[k] *= pad <= k
    if frac is not None:
        out[1 + int_width] = _DOT
        _digits(frac, out[2 + int_width:])
    rows = np.flatnonzero(negative)
    out[pad[rows], rows] = _MINUS
    return out.T


def int_cells(values: np.ndarray) -> np.ndarray:
    """
    Return ``str(v)`` of each int64 value as right-aligned, NUL-padded ASCII cells.

    :param values: (N,) integers (int64 range; the most negative one excluded).
    :returns: (N, width) uint8.
    """
    v = np.asarray(values, dtype=np.int64)
    return _unsigned_text(np.abs(v), v < 0, None, 0)


def stamp_cells(stamp_ns: np.ndarray) -> np.ndarray:
    """
    Return ``f'{s}.{n:09d}'`` of each stamp with ``s, n = divmod(stamp_ns, 10**9)``.

    :param stamp_ns: (N,) int64 stamps, ns (UTC epoch): the cells are seconds, exact to the ns.
    :returns: (N, width) uint8, NUL-padded on the left.
    """
    sec, nsec = np.divmod(np.asarray(stamp_ns, dtype=np.int64), 1_000_000_000)
    return _unsigned_text(np.abs(sec), sec < 0, nsec, 9)


def fixed_cells(values: np.ndarray, decimals: int) -> np.ndarray:
    """
    Return ``format(v, f'.{decimals}f')`` of each float64 value as right-aligned ASCII cells.

    :param values: (N,) float64.
    :param decimals: digits after the point, 1 to 9.
    :returns: (N, width) uint8, NUL-padded on the left.
    """
    if not 1 <= decimals <= 9:
        raise ValueError(f'decimals must be 1 to 9, got {decimals}')
    x = np.asarray(values, dtype=np.float64)
    scale = 10 ** decimals
    with np.errstate(invalid='ignore'):
        big = ~(np.abs(x) < FAST_LIMIT)  # also NaN and inf
    mag = np.where(big, 0.0, np.abs(x)) * float(scale)
    frac = mag - np.floor(mag)
    slow = big | (np.abs(frac - 0.5) <= mag * 2.0 ** -51)
    q = np.rint(mag).astype(np.int64)
    whole, part = np.divmod(q, scale)
    cells = _unsigned_text(whole, np.signbit(x), part, decimals)
    at = np.flatnonzero(slow)
    if at.size == 0:
        return cells
    texts = [format(v, f'.{decimals}f').encode('ascii') for v in x[at].tolist()]
    width = max(cells.shape[1], max(len(t) for t in texts))
    if width > cells.shape[1]:
        cells = np.concatenate([np.zeros((cells.shape[0], width - cells.shape[1]), np.uint8),
                                cells], axis=1)
    for i, text in zip(at.tolist(), texts):
        cells[i] = 0
        cells[i, width - len(text):] = np.frombuffer(text, dtype=np.uint8)
    return cells


def join_rows(columns: Sequence[np.ndarray], sep: bytes = b',') -> bytes:
    """
    Return the rows of ``columns`` (cells of :func:`int_cells`, :func:`fixed_cells`) as text.

    :param columns: (N, width_k) uint8 cells, one array per column, all with N rows.
    :param sep: the cell separator (one byte).
    :returns: the cells of each row joined by ``sep``, each row ended by a newline, as bytes.
    """
    n = columns[0].shape[0]
    mark = np.full((n, 1), sep[0], dtype=np.uint8)
    parts: list[np.ndarray] = []
    for k, col in enumerate(columns):
        if k:
            parts.append(mark)
        parts.append(col)
    parts.append(np.full((n, 1), ord('\n'), dtype=np.uint8))
    return np.concatenate(parts, axis=1).tobytes().translate(None, b'\x00')
