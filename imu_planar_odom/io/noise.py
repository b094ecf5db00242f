"""
Sensor noise from the recording itself: per-axis variances over its stillest window.

``sensor_msgs/Imu`` carries 3x3 covariances of the linear acceleration ((m/s²)²) and the
angular velocity ((rad/s)²). A phone app exports no such figure, but almost every recording
starts or ends with the phone lying still: over such a window the signal is constant and the
sample variance is the sensor's white noise. :func:`estimate_rest_covariance` finds that window.
"""

from __future__ import annotations

from collections.abc import Callable

from imu_planar_odom.io.recording import median_interval_ns
import numpy as np

#: ``rows(lo, hi)`` -> stamps (int64 ns), accel (K, 3) m/s², gyro (K, 3) rad/s.
Rows = Callable[[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]]


#: Length of the stillest window searched by default, s.
REST_WINDOW_S = 1.0

#: Windows scored per numpy block: the search's temporaries do not grow with the recording.
BLOCK_WINDOWS = 1 << 14


def _window_length(n: int, median_dt_ns: float | None, window_s: float) -> int:
    """Return the window length in samples for ``window_s`` at the median sample interval."""
    if median_dt_ns is None:
        return n
    median_dt_s = median_dt_ns * 1e-9
    return int(min(n, max(2, round(window_s / median_dt_s))))


def _total_variance(n: int, rows: Rows) -> np.ndarray:
    """
    Return the unbiased variance of each of the six axes over all ``n`` samples.

    Two passes (the mean, then the squared deviations), each summed over blocks of
    :data:`BLOCK_WINDOWS` samples in order.
    """
    total = np.zeros(6)
    for lo in range(0, n, BLOCK_WINDOWS):
        total = total + _six(rows, lo, lo + BLOCK_WINDOWS).sum(axis=0)
    mean = total / n
    squares = np.zeros(6)
    for lo in range(0, n, BLOCK_WINDOWS):
        d = _six(rows, lo, lo + BLOCK_WINDOWS) - mean
        squares = squares + (d * d).sum(axis=0)
    return squares / (n - 1)


def _six(rows: Rows, lo: int, hi: int) -> np.ndarray:
    """Return samples ``lo`` to ``hi`` as (K, 6): accel then gyro."""
    _, accel, gyro = rows(lo, hi)
    return np.hstack([accel, gyro])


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

    A window of ``window_s`` (converted to samples at the median sample interval) slides over
    the recording one sample at a time. Its score is the sum over the six axes of the window
    variance divided by that axis's variance over the whole recording, so that axes with
    different units and magnitudes weigh equally. The window with the smallest score is taken
    as the rest window and its per-axis unbiased sample variances are returned on the diagonals
    (off-diagonal terms are zero: the axes are treated as independent). A recording shorter than
    one window is used whole.

    Taking the minimum over many windows biases the estimate low: a w-sample variance scatters
    by about sqrt(2 / (w - 1)) relative (14 % for w = 100), and the smallest of thousands of
    windows sits a couple of such spreads below the truth (on a long still recording at 100 Hz
    the variances come out roughly 0.6 to 0.8 of the true ones). If the phone never lies still
    the result includes motion and overstates the noise. Pass explicit covariances when either
    matters. Gaps in the time base are not accounted for (the window is counted in samples).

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
    return estimate_rest_covariance_rows(
        n, lambda lo, hi: (stamp_ns[lo:hi], accel[lo:hi], gyro[lo:hi]),
        median_interval_ns(stamp_ns), window_s)


def estimate_rest_covariance_rows(n: int, rows: Rows, median_dt_ns: float | None,
                                  window_s: float = REST_WINDOW_S
                                  ) -> tuple[np.ndarray, np.ndarray]:
    """
    Estimate the covariances like :func:`estimate_rest_covariance`, reading samples by range.

    Works on one block of :data:`BLOCK_WINDOWS` windows at a time, so its temporaries do not
    grow with the recording.

    :param n: the number of samples.
    :param rows: ``rows(lo, hi)`` returns samples ``lo`` to ``hi`` (exclusive): stamps
        (int64 ns), accel (float64 (K, 3), m/s²) and gyro (float64 (K, 3), rad/s).
    :param median_dt_ns: the median positive sample interval, ns (None: the window is all).
    :param window_s: rest window length, s (> 0).
    :returns: ``(accel_cov, gyro_cov)``, diagonal 3x3, (m/s²)² and (rad/s)².
    :raises ValueError: fewer than two samples or a non-positive window.
    """
    if not window_s > 0:
        raise ValueError(f'window_s must be > 0 s, got {window_s} s')
    if n < 2:
        raise ValueError(f'need at least 2 samples to estimate a variance, got {n}')
    w = _window_length(n, median_dt_ns, window_s)
    total = _total_variance(n, rows)
    scale = np.where(total > 0, total, 1.0)
    # Blocks of windows (each with its w - 1 samples of overlap) bound the temporaries; each
    # block's cumulative sums start afresh, which only makes them more accurate.
    best, start = np.inf, 0
    for lo in range(0, n - w + 1, BLOCK_WINDOWS):
        hi = min(n - w + 1, lo + BLOCK_WINDOWS) + w - 1
        var = _sliding_variance(np.ascontiguousarray(_six(rows, lo, hi).T), w)
        score = (var / scale[:, None]).sum(axis=0)
        k = int(np.argmin(score))
        if score[k] < best:
            best, start = float(score[k]), lo + k
    exact = _six(rows, start, start + w).var(axis=0, ddof=1)
    return np.diag(exact[:3]), np.diag(exact[3:])
