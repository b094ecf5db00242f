"""
The streaming pipeline the node runs: validate a sample, calibrate, then integrate.

Per sample (stamps in integer ns, phone-frame m/s² and rad/s):

1. Any NaN or inf: dropped (``non_finite``).
2. A stamp earlier than the previous accepted one by more than ``time_jump_reset``: a looping
   bag or a restarted phone; calibration restarts from scratch, pose back to the origin
   (``time_jumps``). Any other stamp not after the previous one: dropped (``not_after``).
3. Calibrating: the sample goes to the rest-window estimator (which starts afresh after a
   stamp gap longer than ``max_dt``). A face-down window is refused
   (``face_down``) and the estimator waits for a face-up rest. Once still, the biases are fixed
   and integration starts at the window's last stamp, at the origin with heading
   ``initial_yaw``, at rest.
4. Tracking: a step longer than ``max_dt`` is not integrated across; the sample becomes the new
   time reference (``gaps``). Otherwise the bias-corrected body sample is integrated.

:func:`imu_planar_odom.core.offline.track_arrays` implements the same rules over arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import enum
import math

from imu_planar_odom.core.algorithms import make_algorithm, PlanarState
from imu_planar_odom.core.bias import RestBias, RestWindowEstimator
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import DiagonalCovariance, NoiseModel
from imu_planar_odom.core.errors import FaceDownError
from imu_planar_odom.core.frames import axis_map


class Status(enum.Enum):
    """What :meth:`PlanarTracker.step` did with a sample."""

    CALIBRATING = 'calibrating'
    CALIBRATED = 'calibrated'
    INTEGRATED = 'integrated'
    GAP = 'gap'
    NON_FINITE = 'non_finite'
    NOT_AFTER = 'not_after'
    TIME_JUMP = 'time_jump'
    FACE_DOWN = 'face_down'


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
    calibrations: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counts by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Update:
    """
    Result of one :meth:`PlanarTracker.step`.

    :param status: what happened to the sample.
    :param stamp_ns: the sample's stamp, ns.
    :param state: the pose after the sample, for CALIBRATED (the start pose) and INTEGRATED;
        ``None`` otherwise.
    :param var_xy: variance of x and of y, m²; ``var_yaw`` rad²; ``var_v`` (m/s)².
    :param message: a sentence for the log on refusals and resets, else empty.
    """

    status: Status
    stamp_ns: int
    state: PlanarState | None = None
    var_xy: float = 0.0
    var_yaw: float = 0.0
    var_v: float = 0.0
    message: str = ''


class PlanarTracker:
    """Streaming calibration + integration for one IMU; see the module docstring."""

    def __init__(self, cfg: TrackerConfig) -> None:
        """Create a tracker in the calibrating state."""
        self.cfg = cfg
        self.counters = Counters()
        self._map = axis_map(cfg.forward_axis)
        self._jump_ns = cfg.time_jump_reset_ns
        self._max_dt_ns = cfg.max_dt_ns
        self._estimator = RestWindowEstimator(cfg)
        self.reset()

    def reset(self) -> None:
        """Go back to calibration; the next pose starts at the origin (``~/reset``)."""
        self._estimator.reset()
        self._last_ns: int | None = None
        self.bias: RestBias | None = None
        self.state: PlanarState | None = None
        self._algo = None
        self._cov: DiagonalCovariance | None = None

    @property
    def calibrated(self) -> bool:
        """Return True once the biases are fixed and samples are being integrated."""
        return self.bias is not None

    def step(self, stamp_ns: int, ax: float, ay: float, az: float,
             wx: float, wy: float, wz: float) -> Update:
        """
        Process one sample.

        :param stamp_ns: sample time, ns (``header.stamp``).
        :param ax: specific force along phone x, m/s² (likewise ``ay``, ``az``).
        :param wx: rate about phone x, rad/s (likewise ``wy``, ``wz`` about +z).
        """
        c = self.counters
        c.received += 1
        if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az)
                and math.isfinite(wx) and math.isfinite(wy) and math.isfinite(wz)):
            c.non_finite += 1
            return Update(Status.NON_FINITE, stamp_ns)
        jumped = False
        last = self._last_ns
        if last is not None:
            if stamp_ns < last - self._jump_ns:
                c.time_jumps += 1
                self.reset()
                jumped = True
            elif stamp_ns <= last:
                c.not_after += 1
                return Update(Status.NOT_AFTER, stamp_ns)
        if self.bias is None:
            if last is not None and stamp_ns - last > self._max_dt_ns:
                self._estimator.reset()  # a rest window never bridges a gap
            self._last_ns = stamp_ns
            return self._calibrate(stamp_ns, ax, ay, az, wx, wy, wz, jumped)
        dt_ns = stamp_ns - last
        self._last_ns = stamp_ns
        if dt_ns > self._max_dt_ns:
            c.gaps += 1
            return Update(Status.GAP, stamp_ns, message=(
                f'gap of {dt_ns * 1e-9:.3f} s > max_dt {self.cfg.max_dt:g} s: '
                f'not integrated across'))
        b = self.bias
        m = self._map
        a_fwd = m.fx * ax + m.fy * ay - b.a_fwd
        a_left = m.lx * ax + m.ly * ay - b.a_left
        dt = dt_ns * 1e-9
        state = self._algo.step(dt, a_fwd, a_left, wz - b.w_z)
        var_xy, var_yaw, var_v = self._cov.step(dt, state.v)
        self.state = state
        c.integrated += 1
        return Update(Status.INTEGRATED, stamp_ns, state, var_xy, var_yaw, var_v)

    def _calibrate(self, stamp_ns: int, ax: float, ay: float, az: float,
                   wx: float, wy: float, wz: float, jumped: bool) -> Update:
        """Feed the estimator; on success fix the biases and start integrating."""
        try:
            bias = self._estimator.add(stamp_ns, ax, ay, az, wx, wy, wz)
        except FaceDownError as err:
            self.counters.face_down += 1
            return Update(Status.FACE_DOWN, stamp_ns, message=str(err))
        if bias is None:
            if jumped:
                return Update(Status.TIME_JUMP, stamp_ns, message=(
                    f'time jumped back by more than time_jump_reset '
                    f'{self.cfg.time_jump_reset:g} s: calibrating again'))
            return Update(Status.CALIBRATING, stamp_ns)
        cfg = self.cfg
        self.bias = bias
        self.counters.calibrations += 1
        start = PlanarState(yaw=cfg.initial_yaw)
        self._algo = make_algorithm(cfg.algorithm, start, cfg.min_speed)
        self._cov = DiagonalCovariance(NoiseModel.from_bias(bias, cfg.algorithm, cfg.min_speed))
        self.state = start
        return Update(Status.CALIBRATED, stamp_ns, start, message=bias.describe())
