"""
The noise level that governs sums of a sensor's samples: the long-run standard deviation.

Dead reckoning and rest-window means are sums, and merged phone data is serially correlated,
so the per-sample standard deviation under-states their noise. :func:`long_run_std` estimates
the level that governs them from a still window (a truncated sum over ``lags`` autocovariance
lags, clamped at ``floor`` times the per-sample level). Why, and the estimator:
docs/equations.md, *The noise level of sums*.
"""

from __future__ import annotations

import math

import numpy as np

#: Lags summed by :func:`long_run_std` unless told otherwise.
DEFAULT_LAGS = 2

#: :func:`long_run_std` never returns less than this fraction of the per-sample std.
DEFAULT_FLOOR = 0.5


def long_run_variance(x: np.ndarray, lags: int = DEFAULT_LAGS,
                      floor: float = DEFAULT_FLOOR) -> float:
    """
    Return the long-run variance of the noise in ``x`` (square of :func:`long_run_std`).

    :param x: (n,) samples of a still signal (any unit u); their mean is removed.
    :param lags: autocovariance lags summed, >= 0 (0 gives the plain sample variance).
    :param floor: lower clamp, as a fraction of the per-sample standard deviation.
    :returns: the long-run variance, u²; 0 for fewer than two samples.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.shape[0]
    if n < 2:
        return 0.0
    d = x - x.mean()
    gamma0 = float(np.dot(d, d)) / n
    lags = max(0, min(int(lags), n - 1))
    total = gamma0
    for j in range(1, lags + 1):
        total += 2.0 * float(np.dot(d[:-j], d[j:])) / n
    dof = n - 2 * lags - 1
    total *= n / dof if dof > 0 else n
    plain = gamma0 * n / (n - 1)
    return max(total, floor * floor * plain)


def long_run_dof(n: int, lags: int = DEFAULT_LAGS) -> float:
    """
    Return the effective degrees of freedom of :func:`long_run_variance` over ``n`` samples.

    For white noise each lag estimate has variance σ⁴/n (lag 0: 2σ⁴/n), so the truncated sum
    has variance (2 + 4·lags)·σ⁴/n, that of σ²·χ²_ν/ν with ν = n / (1 + 2·lags). (Correlated
    noise gives a few more; this is the cautious end.)

    :param n: samples in the window.
    :param lags: lags summed.
    """
    return n / (1.0 + 2.0 * max(0, lags))


def predictive_factor(n: int, lags: int = DEFAULT_LAGS) -> float:
    """
    Return ν/(ν - 2): the factor by which a variance estimated from ``n`` samples is raised.

    An error of true variance σ² normalised by an estimate σ̂² ~ σ²·χ²_ν/ν has the mean square
    ν/(ν - 2) (Student's t), not 1: with ν ≈ 20 (one second at 100 Hz, two lags) a
    covariance scaled from σ̂² is about 10 % overconfident unless raised by this factor.
    Windows too short for a finite value (ν <= 4) give 3.

    :param n: samples in the window.
    :param lags: lags summed.
    """
    nu = long_run_dof(n, lags)
    return nu / (nu - 2.0) if nu > 4.0 else 3.0


def long_run_std(x: np.ndarray, lags: int = DEFAULT_LAGS, floor: float = DEFAULT_FLOOR) -> float:
    """
    Return the standard deviation that governs sums and means of the noise in ``x``.

    Use it wherever a per-sample noise is integrated or averaged: the white-noise term of the
    dead-reckoning covariance (σ per sample), and the standard error of a rest-window bias
    (σ_lr / √n). The estimator: docs/equations.md, *The noise level of sums*.

    :param x: (n,) samples of a still signal (any unit u); their mean is removed.
    :param lags: autocovariance lags summed, >= 0 (0 gives the plain sample std, ddof 1).
    :param floor: the result is at least this fraction of the per-sample standard deviation.
    :returns: σ_lr, u; 0 for fewer than two samples.
    """
    return math.sqrt(long_run_variance(x, lags, floor))
