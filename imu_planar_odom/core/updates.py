"""What :meth:`~imu_planar_odom.core.tracker.PlanarTracker.step` returns, and its counts."""

from __future__ import annotations

from dataclasses import dataclass, fields
import enum

from imu_planar_odom.core.algorithms import PlanarState
from imu_planar_odom.core.covariance import OdometryCovariance


class Status(enum.Enum):
    """What :meth:`PlanarTracker.step` did with a sample."""

    CALIBRATING = 'calibrating'
    CALIBRATED = 'calibrated'
    INTEGRATED = 'integrated'
    STATIONARY = 'stationary'
    GAP = 'gap'
    NON_FINITE = 'non_finite'
    NOT_AFTER = 'not_after'
    TIME_JUMP = 'time_jump'
    FACE_DOWN = 'face_down'
    ZERO_STAMP = 'zero_stamp'

    # The members are singletons compared by identity: hash them so too (Enum hashes the name
    # in Python, twice a sample for the node's per-status counts).
    __hash__ = object.__hash__


@dataclass
class Counters:
    """Running counts of what happened to the samples (mutable, owned by one pipeline)."""

    received: int = 0
    integrated: int = 0
    non_finite: int = 0
    not_after: int = 0
    gaps: int = 0
    time_jumps: int = 0
    face_down: int = 0
    zero_stamp: int = 0
    calibrations: int = 0
    stationary: int = 0
    stops: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counts by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Smoothed:
    """
    The poses of a segment corrected at the stop that ends it: the Path as republished.

    :param stamp_ns: the segment's integrated samples' stamps, ns.
    :param xy: their positions (odom x + i·y, m) after the correction.
    """

    stamp_ns: tuple[int, ...]
    xy: tuple[complex, ...]


@dataclass(frozen=True)
class Update:
    """
    Result of one :meth:`PlanarTracker.step`.

    :param status: what happened to the sample.
    :param stamp_ns: the sample's stamp, ns.
    :param state: the pose after the sample, for CALIBRATED (the start pose) and INTEGRATED;
        ``None`` otherwise.
    :param cov: the covariance (:mod:`imu_planar_odom.core.covariance`) of the pose and
        twist, for the states that carry a pose.
    :param message: a sentence for the log on refusals, resets and stops, else empty.
    :param stop: ``'begin'`` or ``'end'`` when a stop begins or ends at this sample, else
        empty.
    :param gap_s: for GAP, the step not integrated across, s.
    :param smoothed: at a stop's begin, the segment before it corrected for the drift its
        velocity revealed (else None).
    """

    status: Status
    stamp_ns: int
    state: PlanarState | None = None
    cov: OdometryCovariance | None = None
    message: str = ''
    stop: str = ''
    gap_s: float = 0.0
    smoothed: Smoothed | None = None

    @property
    def stationary(self) -> bool:
        """
        Return True while the pose is held by a zero-velocity update.

        With ``zupt`` that is so from the calibration instant on: the rest after the window.
        """
        return self.status is Status.STATIONARY or (self.status is Status.CALIBRATED
                                                    and self.stop == 'begin')
