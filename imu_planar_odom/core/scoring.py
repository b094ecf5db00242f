"""
Scoring a track against a ground truth: the accuracy numbers of ``track --truth`` and the demo.

Positions in m in odom, headings in rad (unwrapped); how poses are paired with the truth:
docs/recordings.md, *Scoring against a truth*.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class Reference:
    """
    A ground truth track.

    :param stamp_ns: (N,) int64 increasing stamps, UTC epoch ns.
    :param x: (N,) m in odom; ``y`` likewise.
    :param yaw: (N,) heading, rad, counter-clockwise from odom +x, unwrapped.
    :param d: (N,) path length, m.
    """

    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    d: np.ndarray

    def at(self, stamp_ns: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (inside, x, y, yaw, d) of the truth interpolated at ``stamp_ns``.

        ``inside`` marks the stamps within the truth's time span; the values are for those.
        """
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
        inside = (stamp_ns >= self.stamp_ns[0]) & (stamp_ns <= self.stamp_ns[-1])
        t0 = int(self.stamp_ns[0])
        src = (self.stamp_ns - t0).astype(np.float64)
        dst = (stamp_ns[inside] - t0).astype(np.float64)
        values = (np.interp(dst, src, getattr(self, k)) for k in ('x', 'y', 'yaw', 'd'))
        return (inside, *values)


@dataclass(frozen=True)
class Score:
    """
    How far a track is from the truth.

    :param poses: poses scored (inside the truth's time span).
    :param unscored: poses outside the truth's time span.
    :param rmse_m: position RMSE over the scored poses, m.
    :param max_error_m: largest position error, m.
    :param end_error_m: position error of the last scored pose, m.
    :param path_length_m: the track's path length at the last scored pose, m.
    :param true_path_length_m: the truth's path length there, m.
    :param heading_error_deg: heading error of the last scored pose, deg, wrapped to
        (-180, 180].
    """

    poses: int
    unscored: int
    rmse_m: float
    max_error_m: float
    end_error_m: float
    path_length_m: float
    true_path_length_m: float
    heading_error_deg: float

    @property
    def path_length_error_m(self) -> float:
        """Path length minus the true path length, m."""
        return self.path_length_m - self.true_path_length_m

    @property
    def path_length_error_pct(self) -> float:
        """:attr:`path_length_error_m` in % of the true path length (nan for none)."""
        if self.true_path_length_m <= 0.0:
            return math.nan
        return 100.0 * self.path_length_error_m / self.true_path_length_m


def wrap_deg(angle_rad: float) -> float:
    """Return an angle in degrees wrapped to (-180, 180]."""
    deg = math.degrees(math.remainder(angle_rad, 2.0 * math.pi))
    return 180.0 if deg == -180.0 else deg


def score_track(reference: Reference, stamp_ns: np.ndarray, x: np.ndarray, y: np.ndarray,
                yaw: np.ndarray, d: np.ndarray) -> Score:
    """
    Score a track (stamps in ns; x, y in m in odom; yaw in rad; d in m) against the truth.

    :raises ValueError: no pose lies inside the truth's time span.
    """
    inside, tx, ty, tyaw, td = reference.at(stamp_ns)
    n = int(inside.sum())
    if n == 0:
        raise ValueError('no pose of the track lies inside the time span of the truth: are both '
                         'on the same clock (UTC epoch)?')
    err = np.hypot(np.asarray(x)[inside] - tx, np.asarray(y)[inside] - ty)
    last = int(np.flatnonzero(inside)[-1])
    return Score(poses=n, unscored=int(inside.size - n),
                 rmse_m=float(np.sqrt(np.mean(err * err))), max_error_m=float(err.max()),
                 end_error_m=float(err[-1]), path_length_m=float(d[last]),
                 true_path_length_m=float(td[-1]),
                 heading_error_deg=wrap_deg(float(yaw[last]) - float(tyaw[-1])))


def fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """
    Return the least-squares circle (centre x, centre y, radius), m, through points x, y (m).

    Algebraic (Kåsa) fit: x² + y² = 2·cx·x + 2·cy·y + c.
    """
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    sol = np.linalg.lstsq(a, x * x + y * y, rcond=None)[0]
    cx, cy = sol[0] / 2.0, sol[1] / 2.0
    return float(cx), float(cy), float(math.sqrt(sol[2] + cx * cx + cy * cy))


@dataclass(frozen=True)
class CircleFit:
    """
    Circles fitted to each full turn of a track that goes round and round (the wheel).

    :param centres: (K, 2) centre of each turn, m in odom.
    :param radii: (K,) radius of each turn, m.
    :param overall: (centre x, centre y, radius) fitted to all the turns together, m.
    """

    centres: np.ndarray
    radii: np.ndarray
    overall: tuple[float, float, float]

    @property
    def turns(self) -> int:
        """Return the number of full turns fitted."""
        return int(self.radii.shape[0])

    @property
    def centre_drift_m(self) -> float:
        """Largest distance of a turn's centre from the first turn's centre, m."""
        return float(np.hypot(*(self.centres - self.centres[0]).T).max())


def fit_turns(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, min_speed_m_s: float = 0.0,
              v: np.ndarray | None = None) -> CircleFit:
    """
    Fit a circle to each full turn (2π of unwrapped heading) of a track.

    :param x: (N,) m in odom; ``y`` likewise.
    :param yaw: (N,) heading, rad, unwrapped (turns counted from ``yaw[0]``).
    :param min_speed_m_s: with ``v`` (m/s), only poses faster than this are used (the free
        turns of the wheel, not its spin-up and braking).
    :raises ValueError: not one full turn.
    """
    keep = np.ones(x.shape[0], dtype=bool) if v is None else np.abs(v) > min_speed_m_s
    turn = np.floor(np.abs(yaw - yaw[0]) / (2.0 * math.pi)).astype(np.int64)
    centres, radii = [], []
    complete = int(turn[keep].max()) if keep.any() else 0
    first = int(turn[keep].min()) if keep.any() else 0
    for k in range(first, complete):
        sel = keep & (turn == k)
        if sel.sum() < 8:
            continue
        cx, cy, r = fit_circle(x[sel], y[sel])
        centres.append((cx, cy))
        radii.append(r)
    if not radii:
        raise ValueError('the track does not make one full turn')
    used = keep & (turn < complete)
    return CircleFit(np.asarray(centres), np.asarray(radii), fit_circle(x[used], y[used]))
