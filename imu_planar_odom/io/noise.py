"""
Sensor noise from the recording itself: per-axis variances over its stillest window.

:func:`estimate_rest_covariance` gives the 3x3 covariances of ``sensor_msgs/Imu``, linear
acceleration ((m/s²)²) and angular velocity ((rad/s)²). See docs/recordings.md, *Noise
covariances*.
"""

from __future__ import annotations

import numpy as np


#: Length of the stillest window searched by default, s.
REST_WINDOW_S = 1.0

#: Windows scored per numpy block: the search's temporaries do not grow with the recording.
BLOCK_WINDOWS = 1 << 14


def _window_length(stamp_ns: np.ndarray, window_s: float) -> int:
    """Return the window length in samples for ``window_s`` at the median sample interval."""
    n = stamp_ns.shape[0]
    dt = np.diff(stamp_ns)
    dt = dt[dt > 0]
    if not dt.size:
        return n
    median_dt_s = float(np.median(dt)) * 1e-9
    return int(min(n, max(2, round(window_s / median_dt_s))))


def _six(accel: np.ndarray, gyro: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Return samples ``lo`` to ``hi`` as (K, 6): accel then gyro."""
    return np.hstack([accel[lo:hi], gyro[lo:hi]])


def _total_variance(accel: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """
    Return the unbiased variance of each of the six axes over all samples.

    Two passes (the mean, then the squared deviations), each summed over blocks of
    :data:`BLOCK_WINDOWS` samples in order.
    """
    n = accel.shape[0]
    total = np.zeros(6)
    for lo in range(0, n, BLOCK_WINDOWS):
        total = total + _six(accel, gyro, lo, lo + BLOCK_WINDOWS).sum(axis=0)
    mean = total / n
    squares = np.zeros(6)
    for lo in range(0, n, BLOCK_WINDOWS):
        d = _six(accel, gyro, lo, lo + BLOCK_WINDOWS) - mean
        squares = squares + (d * d).sum(axis=0)
    return squares / (n - 1)


def _sliding_variance(x: np.ndarray, w: int) -> np.ndarray:
    """
    Return the unbiased variance of every ``w``-sample window of each row of ``x``.

    Vectorised with cumulative sums of x and x² (after removing the row means, which keeps
    the cancellation error small for the ~9.81 m/s² gravity offset). Rows are the axes, so
    the sums run along contiguous memory.

    :param x: shape (K, N), one row per axis.
    :param w: window length in samples, 2 <= w <= N.
    :returns: shape (K, N - w + 1); column i is the variance of x[:, i:i + w].
    """
    k, n = x.shape
    xc = x - x.mean(axis=1, keepdims=True)
    s1 = np.zeros((k, n + 1))
    s2 = np.zeros((k, n + 1))
    np.cumsum(xc, axis=1, out=s1[:, 1:])
    np.cumsum(xc * xc, axis=1, out=s2[:, 1:])
    win1 = s1[:, w:] - s1[:, :-w]
    win2 = s2[:, w:] - s2[:, :-w]
    var = (win2 - win1 * win1 / w) / (w - 1)
    return np.maximum(var, 0.0)


def estimate_rest_covariance(stamp_ns: np.ndarray, accel: np.ndarray, gyro: np.ndarray,
                             window_s: float = REST_WINDOW_S
                             ) -> tuple[np.ndarray, np.ndarray]:
    """
    Estimate accelerometer and gyroscope noise covariances from the stillest window.

    The ``window_s`` window (in samples, at the median sample interval) whose variances,
    relative to each axis's variance over the whole recording and summed over the six axes, are
    the smallest gives the per-axis unbiased variances on the diagonals (off-diagonal terms are
    zero); a recording shorter than one window is used whole. Windows are scored
    :data:`BLOCK_WINDOWS` at a time. The estimate runs low, and high if the phone never lies
    still: see docs/recordings.md, *Noise covariances*.

    :param stamp_ns: int64, shape (N,), sample times, ns.
    :param accel: float64, shape (N, 3), specific force, m/s², phone frame.
    :param gyro: float64, shape (N, 3), angular rate, rad/s, phone frame.
    :param window_s: rest window length, s (> 0).
    :returns: ``(accel_cov, gyro_cov)``: diagonal 3x3 float64 matrices in (m/s²)² and
        (rad/s)².
    :raises ValueError: fewer than two samples, mismatched shapes or a non-positive window.
    """
    stamp_ns = np.asarray(stamp_ns)
    accel = np.asarray(accel, dtype=np.float64)
    gyro = np.asarray(gyro, dtype=np.float64)
    n = stamp_ns.shape[0]
    if not window_s > 0:
        raise ValueError(f'window_s must be > 0 s, got {window_s} s')
    if accel.shape != (n, 3) or gyro.shape != (n, 3):
        raise ValueError(f'accel and gyro must have shape ({n}, 3), got {accel.shape} and '
                         f'{gyro.shape}')
    if n < 2:
        raise ValueError(f'need at least 2 samples to estimate a variance, got {n}')
    w = _window_length(stamp_ns, window_s)
    total = _total_variance(accel, gyro)
    scale = np.where(total > 0, total, 1.0)
    # Blocks of windows (each with its w - 1 samples of overlap) bound the temporaries; each
    # block's cumulative sums start afresh, which only makes them more accurate.
    best, start = np.inf, 0
    for lo in range(0, n - w + 1, BLOCK_WINDOWS):
        hi = min(n - w + 1, lo + BLOCK_WINDOWS) + w - 1
        var = _sliding_variance(np.ascontiguousarray(_six(accel, gyro, lo, hi).T), w)
        score = (var / scale[:, None]).sum(axis=0)
        k = int(np.argmin(score))
        if score[k] < best:
            best, start = float(score[k]), lo + k
    exact = _six(accel, gyro, start, start + w).var(axis=0, ddof=1)
    return np.diag(exact[:3]), np.diag(exact[3:])
