"""
The per-sample pipeline the node runs: validate a sample, calibrate, then integrate.

:class:`PlanarTracker` takes stamps in integer ns and phone-frame m/s² and rad/s, and returns
an :class:`~imu_planar_odom.core.updates.Update` per sample; with ``zupt`` it also applies the
stops of :mod:`imu_planar_odom.core.stationary`. :func:`imu_planar_odom.core.offline.
track_arrays` runs the same :meth:`PlanarTracker.step` over a whole recording. The steps and
what each refuses: docs/equations.md, *The pipeline, per sample*.
"""

from __future__ import annotations

from dataclasses import replace
import math

from imu_planar_odom.core.algorithms import make_algorithm, PlanarState
from imu_planar_odom.core.bias import RestBias, RestWindowEstimator
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import ErrorCovariance, NoiseModel, OdometryCovariance
from imu_planar_odom.core.errors import FaceDownError
from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.core.stationary import (BIAS_RANDOM_WALK, BiasEstimate, GYRO_RANDOM_WALK,
                                             MEAN_FACTOR, SPIKE_SIGMAS, StationaryDetector,
                                             StillAverage)
from imu_planar_odom.core.updates import Counters, Status, Update

#: A phone that reads still this long, s, but off its biases is reported once.
OFFSET_WARN_S = 2.0

_isfinite = math.isfinite


def aged(bias: RestBias, stamp_ns: int) -> RestBias:
    """
    Return known biases as of ``stamp_ns``: their variances grown by the bias random walk.

    A bias file from a week ago is less certain than when it was written (the biases drift);
    the growth is that of the zero-velocity updates' estimates
    (:data:`~imu_planar_odom.core.stationary.BIAS_RANDOM_WALK` per second).
    """
    age_s = max(stamp_ns - bias.end_ns, 0) * 1e-9
    return replace(bias, start_ns=stamp_ns, end_ns=stamp_ns,
                   a_fwd_se=math.sqrt(bias.a_fwd_se ** 2 + BIAS_RANDOM_WALK * age_s),
                   a_left_se=math.sqrt(bias.a_left_se ** 2 + BIAS_RANDOM_WALK * age_s),
                   w_z_se=math.sqrt(bias.w_z_se ** 2 + GYRO_RANDOM_WALK * age_s))


class PlanarTracker:
    """Streaming calibration + integration for one IMU; see the module docstring."""

    def __init__(self, cfg: TrackerConfig, start_bias: RestBias | None = None) -> None:
        """
        Create a tracker in the calibrating state.

        :param start_bias: known biases (a bias file): the rest window is skipped and the
            first sample starts the integration, at the origin and at rest.
        """
        self.cfg = cfg
        self._start_bias = start_bias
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
        self._cov: ErrorCovariance | None = None
        self._rest_cov: OdometryCovariance | None = None
        self._detector = StationaryDetector(self.cfg) if self.cfg.zupt else None
        self._stationary = False
        self._initial_rest = False
        self._stop_begin_ns = 0
        self._offset_since: int | None = None
        self._offset_warned = False
        self._still = StillAverage()
        self._estimates: list[BiasEstimate] = []
        self._spike_bias: RestBias | None = None
        self._spike = 0.0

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
        if not (_isfinite(ax) and _isfinite(ay) and _isfinite(az)
                and _isfinite(wx) and _isfinite(wy) and _isfinite(wz)):
            c.non_finite += 1
            return Update(Status.NON_FINITE, stamp_ns)
        if stamp_ns <= 0:  # an unset header.stamp: dropped, never taken for a jump back
            c.zero_stamp += 1
            return Update(Status.ZERO_STAMP, stamp_ns)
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
            if self._start_bias is not None:
                self._last_ns = stamp_ns
                return self._calibrated(stamp_ns, aged(self._start_bias, stamp_ns),
                                        initial_rest=False)
            if last is not None and stamp_ns - last > self._max_dt_ns:
                self._estimator.reset()  # a rest window never bridges a gap
            self._last_ns = stamp_ns
            return self._calibrate(stamp_ns, ax, ay, az, wx, wy, wz, jumped)
        dt_ns = stamp_ns - last
        self._last_ns = stamp_ns
        if dt_ns > self._max_dt_ns:
            c.gaps += 1
            if self._detector is not None:
                self._detector.reset()
            return Update(Status.GAP, stamp_ns, message=(
                f'gap of {dt_ns * 1e-9:.3f} s > max_dt {self.cfg.max_dt:g} s: '
                f'not integrated across'), gap_s=dt_ns * 1e-9)
        dt = dt_ns * 1e-9
        b = self.bias
        m = self._map
        wz_c = wz - b.w_z
        a_fwd = m.fx * ax + m.fy * ay - b.a_fwd
        a_left = m.lx * ax + m.ly * ay - b.a_left
        detector = self._detector
        if detector is None:
            return self._integrate(stamp_ns, dt, a_fwd, a_left, wz_c)
        still = detector.add(stamp_ns, ax, ay, az, wz, a_fwd, a_left, wz_c)
        if self._stationary:
            spike = self._spike_limit(b)
            if still is not False and abs(a_fwd) <= spike and abs(a_left) <= spike:
                self._still.add(stamp_ns, ax, ay, az, wz)
                c.stationary += 1
                return Update(Status.STATIONARY, stamp_ns, self.state, self._rest_cov)
            return self._end_stop(stamp_ns, dt_ns)
        u = self._integrate(stamp_ns, dt, a_fwd, a_left, wz_c)
        if still is True and math.hypot(u.state.v, u.state.v_left) <= self.cfg.zupt_speed:
            return self._begin_stop(u)
        if detector.offset is None:
            self._offset_since = None
        elif self._offset_since is None:
            self._offset_since = stamp_ns
        elif stamp_ns - self._offset_since >= OFFSET_WARN_S * 1e9 and not self._offset_warned:
            self._offset_warned = True
            f, lft = detector.offset
            return replace(u, message=(
                f'the phone reads still for {OFFSET_WARN_S:g} s but its specific force is '
                f'{f:+.3f} m/s² forward and {lft:+.3f} m/s² leftward off the biases (over '
                f'{MEAN_FACTOR:g}·zupt_accel_std_max): not taken for a stop. If it rests, the '
                'biases are off (tilted? ~/reset calibrates again)'))
        return u

    def _spike_limit(self, b: RestBias) -> float:
        """Return the specific force, m/s², that ends a stop with biases ``b`` (cached)."""
        if self._spike_bias is not b:  # once per set of biases, not per sample
            self._spike_bias = b
            self._spike = max(SPIKE_SIGMAS * b.a_fwd_std, self.cfg.zupt_accel_std_max)
        return self._spike

    def _integrate(self, stamp_ns: int, dt: float, a_fwd: float, a_left: float,
                   w_z: float) -> Update:
        """Integrate one bias-corrected body sample."""
        state = self._algo.step(dt, a_fwd, a_left, w_z)
        if self._detector is not None:
            u = complex(math.cos(state.yaw), math.sin(state.yaw))
            self._segment_t += dt
            self._segment_e += dt * u
            self._segment_v2 += dt * dt
            # Position sensitivities to a constant offset error over the segment: forward
            # (Algorithm 1: velocity error δ·τ along the heading) and body-planar (2, 3:
            # velocity error δ_b·Σdt·e^{i·alpha}).
            self._segment_s1 += dt * self._segment_t * u
            self._segment_s3 += dt * self._segment_e
        cov = self._cov.step(dt, state, a_fwd, a_left)
        self.state = state
        self.counters.integrated += 1
        return Update(Status.INTEGRATED, stamp_ns, state, cov)

    # -- zero-velocity updates -------------------------------------------------------------

    def _start_segment(self, state: PlanarState, fresh: bool) -> None:
        """
        Start integrating from ``state`` at rest with the current biases.

        :param fresh: the pose is known exactly (a calibration); else its covariance carries.
        """
        cfg = self.cfg
        self._algo = make_algorithm(cfg.algorithm, state, cfg.min_speed)
        model = NoiseModel.from_bias(self.bias, cfg.algorithm, cfg.min_speed)
        if fresh:
            self._cov = ErrorCovariance(model, state)
        else:
            self._cov.restart(model, state)
        self._rest_cov = self._cov.current
        self._segment_t = 0.0
        self._segment_e = 0j
        self._segment_v2 = 0.0
        self._segment_s1 = 0j
        self._segment_s3 = 0j

    def _begin_stop(self, u: Update) -> Update:
        """Zero the velocity at a stop; use it to correct the accelerometer biases."""
        c = self.counters
        c.stops += 1
        s = u.state
        changes, shift = self._velocity_correction(s, u.stamp_ns)
        self._stop_begin_ns = u.stamp_ns
        # At rest: the same pose and path length, zero velocity and yaw rate.
        held = PlanarState(x=s.x, y=s.y, yaw=s.yaw, d=s.d)
        corrected = bool(self.cfg.zupt_pose_correction and shift)
        if corrected:
            held = replace(held, x=held.x - shift.real, y=held.y - shift.imag)
            changes += f'; pose corrected by {abs(shift):.4f} m for that drift'
        self._rest_cov = self._cov.zupt(conditioned=corrected)
        self.state = held
        self._stationary = True
        self._still = StillAverage()
        speed = math.hypot(s.v, s.v_left)
        return Update(Status.STATIONARY, u.stamp_ns, held, self._rest_cov, message=(
            f'stop {c.stops}: speed {speed:.4f} m/s zeroed after {self._segment_t:.2f} s of '
            f'motion; {changes}'), stop='begin')

    def _velocity_correction(self, s: PlanarState, stamp_ns: int) -> tuple[str, complex]:
        """
        Fold the velocity at a stop into the accelerometer biases.

        :returns: a description of the change, and the position drift (odom x + i·y, m) that
            the offset error this velocity reveals has caused over the segment.
        """
        est = self._estimates
        t = self._segment_t
        if t <= 0.0:
            return 'no motion to learn from', 0j
        if self.cfg.algorithm == 2:
            # Its heading follows its own velocity, so an offset error bends the heading too:
            # the velocity at the stop does not measure the offset.
            return 'Algorithm 2: no velocity correction', 0j
        sigma = max(self.bias.a_fwd_std, 1e-6)
        if self.cfg.algorithm == 1:
            # v = Σ dt·(a_true + δ) with δ the forward offset error: δ = v/T.
            delta = s.v / t
            r = sigma * sigma * self._segment_v2 / (t * t)
            d_fwd = est[0].update(est[0].value + delta, r, stamp_ns)
            d_left = 0.0
            shift = delta * self._segment_s1
        else:
            e = self._segment_e
            if abs(e) < 1e-3 * t:
                return 'the heading turned too much to tell the offset', 0j
            vel = complex(s.v, s.v_left) * complex(math.cos(s.yaw), math.sin(s.yaw))
            delta_b = vel / e
            r = sigma * sigma * self._segment_v2 / abs(e) ** 2
            d_fwd = est[0].update(est[0].value + delta_b.real, r, stamp_ns)
            d_left = est[1].update(est[1].value + delta_b.imag, r, stamp_ns)
            shift = delta_b * self._segment_s3
        self._apply_estimates()
        return (f'velocity correction a_fwd {d_fwd:+.5f} m/s², a_left {d_left:+.5f} m/s² '
                f'(now {self.bias.a_fwd:+.5f}, {self.bias.a_left:+.5f} m/s²)', shift)

    def _end_stop(self, stamp_ns: int, dt_ns: int) -> Update:
        """
        Fold the stop's means into the biases and resume integrating from rest.

        The samples still in the detector's window may hold the onset of the motion: they are
        left out of the means and integrated (with the new biases) instead.
        """
        still = self._still
        window = self._detector.samples
        for t, ax, ay, az, wz, *_ in window[:-1]:
            if t >= still.first_ns and still.n:
                still.remove(ax, ay, az, wz)
        self._stationary = False
        before = self.bias
        n = still.n
        mx, my, mz, mw = still.means()
        est = self._estimates
        tilt = math.degrees(math.atan2(math.hypot(mx, my), mz)) if n else 0.0
        note = ''
        if self._initial_rest:
            # The rest after the calibration window: the biases stay the rest window's, as
            # rest_duration asks (a longer rest_duration averages more of it).
            n = 0
        elif n and mz < 0.0:
            note = f'; the phone lay face-down (mean a_z {mz:+.2f} m/s²): biases kept'
        elif n:
            sig_a = max(before.a_fwd_std, 1e-6)
            sig_w = max(before.gyro_std[2], 1e-7)
            est[2].update(mw, sig_w * sig_w / n, stamp_ns)
            if tilt > self.cfg.max_tilt_deg:
                note = (f'; tilted {tilt:.1f} deg > max_tilt_deg {self.cfg.max_tilt_deg:g}: '
                        'accelerometer biases kept')
            else:
                m = self._map
                est[0].update(m.fx * mx + m.fy * my, sig_a * sig_a / n, stamp_ns)
                est[1].update(m.lx * mx + m.ly * my, sig_a * sig_a / n, stamp_ns)
        initial = self._initial_rest
        self._initial_rest = False
        self._apply_estimates()
        b = self.bias = replace(self.bias, samples=self.bias.samples + n, end_ns=stamp_ns)
        self._start_segment(self.state, fresh=False)
        self._detector.reset()
        # Replay the window's held samples from its oldest on: the motion's onset (only those
        # held since the stop began; the ones before it were integrated already). The last
        # one is this sample; held alone (a gap just before), it is integrated over dt_ns.
        m = self._map
        held = [w for w in window if w[0] >= self._stop_begin_ns]
        prev = held[0][0] if len(held) > 1 else stamp_ns - dt_ns
        for t, ax, ay, az, wz, *_ in held[1:] or held:
            u = self._integrate(t, (t - prev) * 1e-9, m.fx * ax + m.fy * ay - b.a_fwd,
                                m.lx * ax + m.ly * ay - b.a_left, wz - b.w_z)
            prev = t
        # All but the current sample were counted as stationary when they came.
        self.counters.integrated -= max(len(held) - 2, 0)
        span = (stamp_ns - self._stop_begin_ns) * 1e-9
        if initial:
            message = (f'moving: the rest after calibration lasted {span:.2f} s (biases from '
                       'the rest window)')
        else:
            message = (f'stop ended after {n} still samples ({span:.2f} s): bias a_fwd '
                       f'{b.a_fwd - before.a_fwd:+.5f}, a_left '
                       f'{b.a_left - before.a_left:+.5f} m/s², w_z '
                       f'{b.w_z - before.w_z:+.6f} rad/s; now a_fwd={b.a_fwd:+.5f}±'
                       f'{b.a_fwd_se:.5f}, a_left={b.a_left:+.5f}±{b.a_left_se:.5f} m/s², '
                       f'w_z={b.w_z:+.6f}±{b.w_z_se:.6f} rad/s{note}')
        return Update(u.status, stamp_ns, u.state, u.cov, message, stop='end')

    def _apply_estimates(self) -> None:
        """Copy the Kalman estimates into :attr:`bias`."""
        f, lft, w = self._estimates
        self.bias = replace(self.bias, a_fwd=f.value, a_left=lft.value, w_z=w.value,
                            a_fwd_se=math.sqrt(f.var), a_left_se=math.sqrt(lft.var),
                            w_z_se=math.sqrt(w.var))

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
        return self._calibrated(stamp_ns, bias, initial_rest=True)

    def _calibrated(self, stamp_ns: int, bias: RestBias, initial_rest: bool) -> Update:
        """Fix the biases and start integrating at the origin, at rest."""
        cfg = self.cfg
        self.bias = bias
        self.counters.calibrations += 1
        start = PlanarState(yaw=cfg.initial_yaw)
        self.state = start
        self._start_segment(start, fresh=True)
        if self._detector is not None:
            self._estimates = [
                BiasEstimate(bias.a_fwd, bias.a_fwd_se ** 2, BIAS_RANDOM_WALK, stamp_ns),
                BiasEstimate(bias.a_left, bias.a_left_se ** 2, BIAS_RANDOM_WALK, stamp_ns),
                BiasEstimate(bias.w_z, bias.w_z_se ** 2, GYRO_RANDOM_WALK, stamp_ns)]
            # At rest after the window: stationary until the phone moves.
            self._detector.reset()
            self._stationary = initial_rest
            self._initial_rest = initial_rest
            self._stop_begin_ns = stamp_ns
            self._still = StillAverage()
        return Update(Status.CALIBRATED, stamp_ns, start, self._rest_cov, bias.describe(),
                      stop='begin' if self._stationary else '')
