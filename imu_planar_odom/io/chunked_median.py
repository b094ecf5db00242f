"""
The exact median of values read in chunks, in memory that does not grow with their number.

:func:`chunked_median` gives what :func:`numpy.median` gives for the concatenated values, bit
for bit: the middle value, or the mean (as numpy computes it) of the two middle values. It
finds them by selection over a few passes: one for the smallest and largest values, then
passes that count the values into :data:`BINS` equal bins of the remaining range and keep
the bin holding the wanted rank, until the bin is a single value. Values are mapped to
unsigned 64-bit keys that sort like them (two's complement for integers, IEEE 754 bit
patterns for floats), so a 64-bit range takes at most four counting passes; sample intervals
of a phone recording, a few microseconds apart, take one or two.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

import numpy as np

#: Bins of one counting pass.
BINS = 1 << 16

_SIGN = np.uint64(1 << 63)

Chunks = Callable[[], Iterable[np.ndarray]]


def _keys(values: np.ndarray) -> np.ndarray:
    """Return uint64 keys that sort like ``values`` (int64, or float64 without NaN)."""
    if values.dtype == np.int64:
        return values.view(np.uint64) ^ _SIGN
    if values.dtype == np.float64:
        bits = values.view(np.uint64)
        return np.where(bits >= _SIGN, ~bits, bits | _SIGN)
    raise TypeError(f'chunked_median: need int64 or float64 values, got {values.dtype}')


def _value(key: int, dtype: np.dtype) -> np.ndarray:
    """Return the one-element array of ``dtype`` whose key is ``key``."""
    k = np.array([key], dtype=np.uint64)
    if dtype == np.int64:
        return (k ^ _SIGN).view(np.int64)
    bits = np.where(k >= _SIGN, k ^ _SIGN, ~k)
    return bits.view(np.float64)


def _kth_key(chunks: Callable[[], Iterator[np.ndarray]], k: int, lo: int, hi: int) -> int:
    """Return the key of rank ``k`` (0-based) among the keys, all within ``lo .. hi``."""
    while lo < hi:
        width = -(-(hi - lo + 1) // BINS)
        counts = np.zeros(BINS, dtype=np.int64)
        ulo, uhi, uwidth = np.uint64(lo), np.uint64(hi), np.uint64(width)
        for keys in chunks():
            inside = keys[(keys >= ulo) & (keys <= uhi)]
            counts += np.bincount(((inside - ulo) // uwidth).astype(np.intp), minlength=BINS)
        cum = np.cumsum(counts)
        b = int(np.searchsorted(cum, k, side='right'))
        k -= int(cum[b - 1]) if b else 0
        lo, hi = lo + b * width, min(hi, lo + (b + 1) * width - 1)
    return lo


def chunked_median(chunks: Chunks) -> float | None:
    """
    Return ``float(numpy.median(numpy.concatenate(list(chunks()))))``, reading chunk by chunk.

    :param chunks: called once per pass, it yields the values again in chunks (int64, or
        float64 without NaN; every chunk of one dtype).
    :returns: the median, or None when there are no values.
    """
    n = 0
    lo = hi = None
    dtype = None
    for part in chunks():
        if part.size == 0:
            continue
        dtype = part.dtype
        keys = _keys(part)
        n += int(part.size)
        small, large = int(keys.min()), int(keys.max())
        lo = small if lo is None else min(lo, small)
        hi = large if hi is None else max(hi, large)
    if dtype is None or lo is None or hi is None:
        return None

    def keyed() -> Iterator[np.ndarray]:
        for part in chunks():
            yield _keys(part)

    ranks = (n // 2,) if n % 2 else (n // 2 - 1, n // 2)
    middle = np.concatenate([_value(_kth_key(keyed, r, lo, hi), dtype) for r in ranks])
    return float(np.mean(middle))


def chunked_median_above(chunks: Chunks, threshold: float) -> bool:
    """
    Return ``numpy.median(values) > threshold`` in one pass over the chunks.

    With ``c`` of ``n`` values above the threshold: for odd ``n`` the median is above when
    ``c > n / 2``; for even ``n`` it is when ``c > n / 2`` (both middle values are above, and
    so is their rounded mean), it is not when ``c < n / 2``, and at ``c = n / 2`` the middle
    values are the largest value not above and the smallest value above, whose mean is
    computed as numpy computes it.

    :param chunks: called once, it yields the values (finite float64, small enough that two
        add up without overflow: below 8e307 in magnitude) in chunks.
    :param threshold: the value compared with.
    :raises ValueError: there are no values.
    """
    n = above = 0
    low = high = None
    for part in chunks():
        if part.size == 0:
            continue
        up = part > threshold
        k = int(np.count_nonzero(up))
        n += int(part.size)
        above += k
        if k:
            m = float(part[up].min())
            high = m if high is None else min(high, m)
        if k < part.size:
            m = float(part[~up].max())
            low = m if low is None else max(low, m)
    if n == 0:
        raise ValueError('chunked_median_above: no values')
    if 2 * above != n:
        return 2 * above > n
    return float(np.mean(np.array([low, high]))) > threshold
