"""
The propagated Odometry covariance: exact, consistent, and the right size on the simulator.

- the recursion equals a dense error-state reference written from the equations;
- zero-velocity updates collapse the velocity and carry the pose (and the bias correlation);
- a Monte-Carlo of the algorithm recursion itself matches the predicted covariance;
- the NEES of the position on seeded simulations lies in the chi-square band, with and
  without zero-velocity updates.
"""

from __future__ import annotations

from dataclasses import fields, replace
import math
from statistics import NormalDist
from types import SimpleNamespace

from imu_planar_odom.core.algorithms import ALGORITHMS, integrate, PlanarState
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import (ErrorCovariance, NoiseModel, OdometryCovariance,
                                             UNOBSERVED_VARIANCE, yaw_rate_variance)
from imu_planar_odom.core.frames import axis_map
from imu_planar_odom.core.noise import long_run_std, predictive_factor
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.sim.motion import truth_at
from imu_planar_odom.sim.phone import PhoneModel, read_motion, Sampling
from imu_planar_odom.sim.scenarios import merge_streams, SCENARIOS, simulate_scenario
import numpy as np
import pytest

J = np.array([[0.0, -1.0], [1.0, 0.0]])  # multiplication by i


def from_variances(sigma_fwd: float, sigma_left: float, sigma_w: float, var_b_fwd: float,
                   var_b_left: float, var_b_w: float, algorithm: int) -> NoiseModel:
    """
    Return the model of explicit values.

    :param sigma_fwd: white noise of a_fwd per sample, m/s²; ``sigma_left`` of a_left.
    :param sigma_w: white noise of w_z per sample, rad/s.
    :param var_b_fwd: variance of the a_fwd bias error, (m/s²)²; ``var_b_left`` of a_left.
    :param var_b_w: variance of the w_z bias error, (rad/s)².
    """
    return NoiseModel(sigma_a=sigma_fwd, sigma_w=sigma_w, se_a=math.sqrt(var_b_fwd),
                      se_w=math.sqrt(var_b_w), algorithm=algorithm, min_speed=0.01,
                      sigma_a_left=sigma_left, se_a_left=math.sqrt(var_b_left))


def from_samples(a_fwd: np.ndarray, a_left: np.ndarray, w_z: np.ndarray,
                 algorithm: int) -> NoiseModel:
    """
    Return the model of the samples of the still window whose means are the biases.

    Each noise is the long-run standard deviation of its samples, raised by the predictive
    factor (the level is itself estimated from the window), and each bias standard error that
    over √n (the variance of a mean of correlated noise).
    """
    n = len(a_fwd)
    scale = math.sqrt(predictive_factor(n))
    s_f, s_l, s_w = (scale * long_run_std(x) for x in (a_fwd, a_left, w_z))
    root = math.sqrt(n)
    return NoiseModel(sigma_a=s_f, sigma_w=s_w, se_a=s_f / root, se_w=s_w / root,
                      algorithm=algorithm, min_speed=0.01, sigma_a_left=s_l,
                      se_a_left=s_l / root)


def _model(algorithm: int, timing: float = 0.0) -> NoiseModel:
    """Return a model with unequal axes (so a swapped sum would show), m/s², rad/s."""
    m = from_variances(sigma_fwd=0.012, sigma_left=0.02, sigma_w=0.002, var_b_fwd=1.2e-6,
                       var_b_left=2.5e-6, var_b_w=4e-8, algorithm=algorithm)
    return replace(m, timing_samples=timing)


def _inputs(n: int, seed: int, gaps: bool = True) -> tuple[np.ndarray, ...]:
    """Return dt (s), a_fwd, a_left (m/s²), w_z (rad/s) of a wandering random motion."""
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.005, 0.02, n)
    if gaps:
        dt[rng.integers(0, n, 3)] = 0.0
    a_fwd = rng.normal(0.0, 0.3, n) + 0.05
    a_left = rng.normal(0.0, 0.3, n)
    w_z = 0.3 + rng.normal(0.0, 0.5, n)
    return dt, a_fwd, a_left, w_z


def _stream(model: NoiseModel, dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray,
            w_z: np.ndarray, cov: ErrorCovariance | None = None,
            start: PlanarState | None = None) -> tuple[list[OdometryCovariance], PlanarState]:
    """Run the algorithm and :meth:`ErrorCovariance.step` sample by sample."""
    algo = ALGORITHMS[model.algorithm](start)
    cov = cov or ErrorCovariance(model, start)
    out, s = [], start
    for h, af, al, w in zip(dt.tolist(), a_fwd.tolist(), a_left.tolist(), w_z.tolist()):
        s = algo.step(h, af, al, w)
        out.append(cov.step(h, s, af, al))
    return out, s


def _covariances(model: NoiseModel, dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray,
                 w_z: np.ndarray, start: PlanarState | None = None) -> OdometryCovariance:
    """Return the covariance after each sample, as arrays."""
    return _as_arrays(_stream(model, dt, a_fwd, a_left, w_z, start=start)[0])


def _as_arrays(rows: list[OdometryCovariance]) -> OdometryCovariance:
    """Stack per-sample covariances into one with array fields."""
    return OdometryCovariance(*np.array(rows, dtype=np.float64).reshape(-1, 12).T)


def _dense(model: NoiseModel, dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray,
           w_z: np.ndarray, joint0: np.ndarray, start: PlanarState | None = None
           ) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """
    Propagate the linearised error state densely: P <- F·P·Fᵀ + G·Q·Gᵀ per sample.

    State (x, y, yaw, vx, vy, b_f, b_l, b_w): Algorithm 1 keeps its speed error in vx,
    Algorithms 2 and 3 the world velocity error. ``joint0`` is the initial covariance,
    8x8, or 12x12 with tilt tracking (Algorithms 1, 3): the rows 8-11 roll, pitch, b_wx, b_wy.

    :returns: per sample (pose 3x3, twist 3x3 over v, v_left, yaw rate in base_link), and the
        final covariance.
    """
    alg = model.algorithm
    algo = ALGORITHMS[alg](start)
    p = joint0.copy()
    tilt = model.gravity > 0.0 and alg != 2
    n, n_noise = (12, 5) if tilt else (8, 3)
    q = np.diag([model.sigma_fwd ** 2, model.sigma_left ** 2, model.sigma_w ** 2,
                 model.sigma_w_xy ** 2, model.sigma_w_xy ** 2][:n_noise])
    out = []
    prev_yaw = (start or PlanarState()).yaw
    for h, af, al, w in zip(dt, a_fwd, a_left, w_z):
        s = algo.step(h, af, al, w)
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        rot = np.array([[c, -sn], [sn, c]])
        f = np.eye(n)
        g = np.zeros((n, n_noise))
        if tilt:
            # Tilt change errors (roll 8, pitch 9) from the x/y gyro errors (10, 11), turned by
            # the yaw rate; the levelled force errs by g·(δpitch, -δroll), with the new ones.
            f[8, 10], f[8, 9], g[8, 3] = -h, h * w, h
            f[9, 11], f[9, 8], g[9, 4] = -h, -h * w, h
            tilt_force = model.gravity * np.vstack([f[9], -f[8]])
            tilt_noise = model.gravity * np.vstack([g[9], -g[8]])
        if alg == 2:
            # V_n = V_{n-1} + h·(a_fwd + i·a_left)·u_{n-1}; alpha_n = arg V_n; r_n += h·V_n.
            c0, s0 = math.cos(prev_yaw), math.sin(prev_yaw)
            rot0 = np.array([[c0, -s0], [s0, c0]])
            ja = J @ (rot0 @ np.array([af, al]))
            for k in range(2):
                f[3 + k, 5:7] -= h * rot0[k]
                g[3 + k, 0:2] += h * rot0[k]
                f[3 + k, 2] += h * ja[k]
            vel = np.array([s.v * c, s.v * sn])
            if vel @ vel > model.min_speed ** 2:
                d_arg = np.array([-vel[1], vel[0]]) / (vel @ vel)
                f[2] = d_arg @ f[3:5]
                g[2] = d_arg @ g[3:5]
            for k in range(2):
                f[k] += h * f[3 + k]
                g[k] += h * g[3 + k]
            p = f @ p @ f.T + g @ q @ g.T
            e = vel / np.linalg.norm(vel) if vel @ vel > 0 else rot[:, 0]
            twist = np.array([[e @ p[3:5, 3:5] @ e, 0.0, 0.0], [0.0, UNOBSERVED_VARIANCE, 0.0],
                              [0.0, 0.0, UNOBSERVED_VARIANCE]])
            out.append((p[:3, :3].copy(), twist))
            prev_yaw = s.yaw
            continue
        f[2, 7], g[2, 2] = -h, h
        if alg == 1:
            f[3, 5], g[3, 0] = -h, h
            if tilt:
                f[3] += h * tilt_force[0]
                g[3] += h * tilt_noise[0]
            jv = J @ (s.v * rot[:, 0])
            for k in range(2):
                f[k] += h * (rot[k, 0] * f[3] + jv[k] * f[2])
                g[k] += h * (rot[k, 0] * g[3] + jv[k] * g[2])
        else:
            ja = J @ (rot @ np.array([af, al]))
            for k in range(2):
                f[3 + k, 5:7] -= h * rot[k]
                g[3 + k, 0:2] += h * rot[k]
                f[3 + k] += h * ja[k] * f[2]
                g[3 + k] += h * ja[k] * g[2]
                if tilt:
                    f[3 + k] += h * rot[k] @ tilt_force
                    g[3 + k] += h * rot[k] @ tilt_noise
            for k in range(2):
                f[k] += h * f[3 + k]
                g[k] += h * g[3 + k]
        cross_w = -f @ p[:, 7] + g @ q[:, 2]  # with the published rate m_n - δb_w
        var_w = p[7, 7] + q[2, 2]
        p = f @ p @ f.T + g @ q @ g.T
        if alg == 1:
            twist = np.array([[p[3, 3], 0.0, cross_w[3]], [0.0, UNOBSERVED_VARIANCE, 0.0],
                              [cross_w[3], 0.0, var_w]])
        else:
            vel = np.array([s.v * c - s.v_left * sn, s.v * sn + s.v_left * c])
            lin = np.zeros((2, n))
            lin[:, 3:5] = rot.T
            lin[:, 2] = -rot.T @ (J @ vel)
            body = lin @ p @ lin.T
            cb = lin @ cross_w
            twist = np.array([[body[0, 0], body[0, 1], cb[0]], [body[1, 0], body[1, 1], cb[1]],
                              [cb[0], cb[1], var_w]])
        out.append((p[:3, :3].copy(), twist))
    return out, p


def _dense_zupt(model: NoiseModel, p: np.ndarray, new_biases: bool) -> np.ndarray:
    """Return the dense covariance after a zero-velocity update (optionally new biases)."""
    p = p.copy()
    p[3:5, :] = 0.0
    p[:, 3:5] = 0.0
    if new_biases:
        p[5:, :] = 0.0
        p[:, 5:] = 0.0
        p[5, 5], p[6, 6], p[7, 7] = model.var_b_fwd, model.var_b_left, model.var_b_w
        if p.shape[0] > 8:
            p[10, 10] = p[11, 11] = model.se_w_xy ** 2
    return p


def _joint0(model: NoiseModel, pose: np.ndarray | None = None,
            cross: np.ndarray | None = None) -> np.ndarray:
    """Return the initial covariance (12x12 with tilt rows): carried pose, exact velocity."""
    tilt = model.gravity > 0.0 and model.algorithm != 2
    p = np.zeros((12, 12) if tilt else (8, 8))
    p[5, 5], p[6, 6], p[7, 7] = model.var_b_fwd, model.var_b_left, model.var_b_w
    if tilt:
        p[10, 10] = p[11, 11] = model.se_w_xy ** 2
    if pose is not None:
        p[:3, :3] = pose
    if cross is not None:
        p[:3, 5:8] = cross
        p[5:8, :3] = cross.T
    return p


def _random_carried(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Return a random pose covariance (m², rad²) and a pose-bias cross-covariance."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, 3)) * np.array([0.05, 0.05, 0.01])
    return a @ a.T, rng.normal(size=(3, 3)) * 2e-7


def _assert_close(got: np.ndarray, want: np.ndarray, rel: float) -> None:
    """Assert ``got`` equals ``want`` within ``rel`` of the largest entry of ``want``."""
    scale = np.abs(want).max()
    assert np.abs(got - want).max() <= rel * scale, np.abs(got - want).max() / scale


# -- exactness ------------------------------------------------------------------------------

@pytest.mark.parametrize('tilt', [False, True], ids=['level', 'tilt'])
@pytest.mark.parametrize('algorithm', [1, 2, 3])
@pytest.mark.parametrize('carried', ['none', 'pose', 'pose+bias'])
def test_recursion_equals_dense_reference(algorithm: int, carried: str, tilt: bool) -> None:
    model = _model(algorithm)
    if tilt:  # Algorithm 2 stays level: its tilt rows must stay 0
        model = replace(model, gravity=9.81, sigma_w_xy=0.003, se_w_xy=2e-4)
    dt, a_fwd, a_left, w_z = _inputs(400, seed=algorithm)
    pose = cross = None
    if carried != 'none':
        pose, cross = _random_carried(4)
        cross = cross if carried == 'pose+bias' else None
    ref, _ = _dense(model, dt, a_fwd, a_left, w_z, _joint0(model, pose, cross))
    cov = ErrorCovariance(model)
    cov.p[:] = _joint0(model, pose, cross)  # what a stop carries
    got, _ = _stream(model, dt, a_fwd, a_left, w_z, cov)
    for cov, (ref_pose, ref_twist) in zip(got, ref):
        _assert_close(cov.pose_matrix(), ref_pose, 1e-10)
        _assert_close(cov.twist_matrix(), ref_twist, 1e-10)


@pytest.mark.parametrize('algorithm', [1, 3])
@pytest.mark.parametrize('new_biases', [False, True])
def test_zupt_collapses_velocity_and_carries_pose(algorithm: int, new_biases: bool) -> None:
    model = _model(algorithm)
    after = replace(model, se_a=0.5 * model.se_a, se_w=2.0 * model.se_w)
    dt, a_fwd, a_left, w_z = _inputs(600, seed=21, gaps=False)
    stop = 299
    first, second = slice(0, stop + 1), slice(stop + 1, None)
    cov = ErrorCovariance(model)
    rows1, s = _stream(model, dt[first], a_fwd[first], a_left[first], w_z[first], cov)
    before = cov.current
    assert before.v_v > 0.0
    rest = cov.restart(after) if new_biases else cov.zupt()
    assert rest is cov.current
    assert rest.v_v == rest.v_vl == rest.v_w == rest.vl_w == 0.0
    if algorithm == 3:
        assert rest.vl_vl == 0.0
    # The pose covariance carries unchanged (less the timing term, zero here).
    np.testing.assert_array_equal(rest.pose_matrix(), before.pose_matrix())
    assert rest.w_w == pytest.approx(yaw_rate_variance(after if new_biases else model))
    held = PlanarState(x=s.x, y=s.y, yaw=s.yaw, d=s.d)
    rows2, _ = _stream(model, dt[second], a_fwd[second], a_left[second], w_z[second], cov,
                       held)
    # Reference: the dense recursion with the velocity error zeroed at the stop and, for new
    # biases, the bias block restarted independent at the new variances.
    ref1, p = _dense(model, dt[first], a_fwd[first], a_left[first], w_z[first],
                     _joint0(model))
    nxt = after if new_biases else model
    ref2, _ = _dense(nxt, dt[second], a_fwd[second], a_left[second], w_z[second],
                     _dense_zupt(nxt, p, new_biases), held)
    for c, (rp, rt) in zip(rows1 + rows2, ref1 + ref2):
        _assert_close(c.pose_matrix(), rp, 1e-10)
        _assert_close(c.twist_matrix(), rt, 1e-10)


@pytest.mark.parametrize('algorithm', [1, 3])
def test_covariance_is_psd_and_grows_driving_straight(algorithm: int) -> None:
    model = _model(algorithm, timing=1.0)
    dt, a_fwd, a_left, w_z = _inputs(20_000, seed=31)
    cov = _covariances(model, dt, a_fwd, a_left, w_z)
    for m in (cov.pose_matrix(), cov.twist_matrix()[:, ::2, ::2] if algorithm == 1
              else cov.twist_matrix()):
        eig = np.linalg.eigvalsh(m)
        assert np.all(eig >= -1e-12 * np.abs(eig).max(axis=1, keepdims=True))
    assert np.all(np.diff(cov.yaw_yaw) >= 0.0) and np.all(np.diff(cov.w_w) == 0.0)
    # Straight ahead (speeding up, then cruising): every variance grows.
    n = 3000
    dt = np.full(n, 0.01)
    a_fwd = np.where(np.arange(n) < 500, 0.4, 0.0)
    zero = np.zeros(n)
    start = PlanarState(yaw=0.7)
    out = integrate(algorithm, dt, a_fwd, zero, zero, start)
    cov = _covariances(model, dt, a_fwd, zero, zero, start)
    trace = cov.x_x + cov.y_y
    assert np.all(np.diff(trace) > 0.0)
    assert np.all(np.diff(cov.v_v) > 0.0)
    if algorithm == 1:
        assert np.all(np.diff(cov.yaw_yaw) > 0.0)
    # Along the track (the heading error only moves across it): the bias through Σ dt·T, the
    # noise of sample k through T_n - T_{k-1}, and the timing term (dt·v)².
    t = np.cumsum(dt)
    c, s = math.cos(0.7), math.sin(0.7)
    along = cov.x_x * c * c + 2 * cov.x_y * c * s + cov.y_y * s * s
    t_prev = np.concatenate([[0.0], t[:-1]])
    want = (model.var_b_fwd * np.sum(dt * t) ** 2
            + model.sigma_fwd ** 2 * np.sum(dt ** 2 * (t[-1] - t_prev) ** 2)
            + (dt[-1] * out['v'][-1]) ** 2)
    assert along[-1] == pytest.approx(want, rel=1e-9)


# -- the linearisation against a Monte-Carlo of the recursion ----------------------------

@pytest.mark.parametrize('algorithm', [1, 3])
def test_monte_carlo_of_the_recursion_matches(algorithm: int) -> None:
    """Perturb the inputs of the algorithm's own recursion; compare the error spread."""
    model = from_variances(sigma_fwd=0.05, sigma_left=0.08, sigma_w=0.01,
                           var_b_fwd=0.004 ** 2, var_b_left=0.006 ** 2, var_b_w=0.002 ** 2,
                           algorithm=algorithm)
    model = replace(model, timing_samples=0.0)
    n, runs = 1500, 400
    dt = np.full(n, 0.01)
    t = np.cumsum(dt)
    a_fwd = 0.25 * np.sin(0.5 * t)
    v = np.cumsum(dt * a_fwd) + 0.2
    w_z = 0.6 * np.sin(0.3 * t + 0.5)
    a_left = v * w_z  # the centripetal acceleration of the motion
    start = PlanarState(v=0.2)
    truth = integrate(algorithm, dt, a_fwd, a_left, w_z, start)
    rng = np.random.default_rng(41)
    checks = np.array([n // 4, n // 2, 3 * n // 4, n - 1])
    errors = np.empty((runs, checks.size, 4))
    sd_b = np.sqrt([model.var_b_fwd, model.var_b_left, model.var_b_w])
    for r in range(runs):
        b = rng.normal(0.0, sd_b)
        est = integrate(algorithm, dt, a_fwd + rng.normal(0.0, model.sigma_fwd, n) - b[0],
                        a_left + rng.normal(0.0, model.sigma_left, n) - b[1],
                        w_z + rng.normal(0.0, model.sigma_w, n) - b[2], start)
        errors[r] = np.stack([est[k] - truth[k] for k in ('x', 'y', 'yaw', 'v')], -1)[checks]
    # Algorithm 3's velocity is known exactly at the start (Algorithm 1's too: v0 given).
    pred = _covariances(model, dt, a_fwd, a_left, w_z, start)
    for j, k in enumerate(checks):
        want = np.zeros((4, 4))
        want[:3, :3] = pred.pose_matrix()[k]
        want[3, 3] = pred.v_v[k]
        sample = np.cov(errors[:, j].T)
        sd_want, sd_got = np.sqrt(np.diag(want)), np.sqrt(np.diag(sample))
        np.testing.assert_allclose(sd_got, sd_want, rtol=0.1)  # variances within ~20 %
        corr_want = want[:3, :3] / np.outer(sd_want[:3], sd_want[:3])
        corr_got = sample[:3, :3] / np.outer(sd_got[:3], sd_got[:3])
        np.testing.assert_allclose(corr_got, corr_want, atol=0.12)
        e = errors[:, j, :3]
        nees = np.einsum('ri,ij,rj->r', e, np.linalg.inv(want[:3, :3]), e)
        assert nees.mean() == pytest.approx(3.0, rel=0.15)


# -- the long-run noise ---------------------------------------------------------------

def test_long_run_std_of_white_and_interpolated_noise() -> None:
    rng = np.random.default_rng(51)
    white = rng.normal(0.0, 0.012, 40_000)
    assert long_run_std(white) == pytest.approx(0.012, rel=0.05)
    assert long_run_std(white, lags=0) == pytest.approx(np.std(white, ddof=1), rel=1e-12)
    # Linear interpolation at 0.44 between samples: per-sample std 0.71 σ, the sums keep σ.
    merged = 0.56 * white[:-1] + 0.44 * white[1:]
    assert np.std(merged) == pytest.approx(0.012 * math.hypot(0.56, 0.44), rel=0.03)
    assert long_run_std(merged) == pytest.approx(0.012, rel=0.05)
    assert long_run_std(merged, lags=1) == pytest.approx(0.012, rel=0.05)
    # A sum of n merged samples has the long-run spread, not the per-sample one.
    sums = merged[:39_900].reshape(-1, 100).sum(axis=1)
    assert np.std(sums) / 10.0 == pytest.approx(0.012, rel=0.1)
    # Anti-correlated noise would give ~0: clamped at half the per-sample std.
    alternating = white[1:] - white[:-1]
    assert long_run_std(alternating) == pytest.approx(0.5 * np.std(alternating, ddof=1))
    assert long_run_std(np.array([1.0])) == 0.0


def test_merged_simulator_noise_is_correlated() -> None:
    """Raw σ 0.012 m/s² (and 1 mg digits): the merge leaves ≈ 0.009 per sample, σ for sums."""
    run = simulate_scenario('straight', Sampling(seed=3, rest_s=40.0, rest_after_s=0.5))
    a = run.recording.accel[50:3_900, :2]
    raw = math.sqrt(0.012 ** 2 + (9.80665e-3) ** 2 / 12.0)
    for k in range(2):
        assert np.std(a[:, k]) == pytest.approx(0.0087, rel=0.08)
        assert long_run_std(a[:, k]) == pytest.approx(raw, rel=0.08)
    g = run.recording.gyro[50:3_900, 2]
    assert long_run_std(g) == pytest.approx(np.std(g), rel=0.08)  # not interpolated


# -- the model from a RestBias --------------------------------------------------------

def _rest_bias(**extra: object) -> SimpleNamespace:
    """Return a stand-in for :class:`RestBias` with the fields ``from_bias`` reads."""
    return SimpleNamespace(a_fwd_se=0.0009, a_left_se=0.0011, w_z_se=0.0002,
                           accel_std=(0.009, 0.008, 0.01), gyro_std=(0.002, 0.002, 0.0021),
                           a_fwd_std=math.hypot(0.009, 0.008) / math.sqrt(2.0), samples=101,
                           **extra)


def test_noise_model_from_bias_with_and_without_long_run_fields() -> None:
    old = NoiseModel.from_bias(_rest_bias(), 1, 0.01)
    assert old.sigma_a == pytest.approx(math.hypot(0.009, 0.008) / math.sqrt(2.0))
    assert old.sigma_w == 0.0021 and old.se_a == 0.0009
    assert old.var_b_left == pytest.approx(0.0011 ** 2) and old.var_b_w == 0.0002 ** 2
    new = NoiseModel.from_bias(_rest_bias(accel_lr_std=(0.012, 0.012, 0.013),
                                          gyro_lr_std=(0.002, 0.002, 0.0022)), 3, 0.01)
    assert new.sigma_fwd == pytest.approx(0.012) and new.sigma_left == pytest.approx(0.012)
    assert new.sigma_w == 0.0022
    assert yaw_rate_variance(old) == pytest.approx(0.0021 ** 2 + 0.0002 ** 2)
    assert yaw_rate_variance(replace(old, algorithm=2)) == UNOBSERVED_VARIANCE


# -- the NEES on the simulator --------------------------------------------------------

def chi2_ppf(p: float, dof: int) -> float:
    """Return the chi-square quantile (Wilson-Hilferty: within 0.1 % for dof >= 20)."""
    z = NormalDist().inv_cdf(p)
    c = 2.0 / (9.0 * dof)
    return dof * (1.0 - c + z * math.sqrt(c)) ** 3


def nees_band(runs: int, dof: int = 2) -> tuple[float, float]:
    """Return the two-sided 95 % band of the mean of ``runs`` chi-square(dof) values."""
    k = runs * dof
    return chi2_ppf(0.025, k) / runs, chi2_ppf(0.975, k) / runs


def test_nees_band_for_fifty_runs() -> None:
    low, high = nees_band(50)
    assert low == pytest.approx(1.48, abs=0.005) and high == pytest.approx(2.59, abs=0.005)
    assert chi2_ppf(0.975, 100) == pytest.approx(129.561, rel=1e-3)  # the table value


SEEDS = range(50)
MOMENTS = 10
#: The stop-and-go check is of the mean over all moments and runs: fewer runs suffice.
STOP_AND_GO_SEEDS = range(20)


def _plain_config(algorithm: int) -> TrackerConfig:
    """Return the configuration of plain integration (no stops) for ``algorithm``."""
    names = {f.name for f in fields(TrackerConfig)}
    return TrackerConfig(algorithm=algorithm, **({'zupt': False} if 'zupt' in names else {}))


def _noise_free_error(name: str, sampling: Sampling, first: int, algorithm: int,
                      stamps: np.ndarray) -> np.ndarray:
    """Return the position error (N, 2) of the algorithm on a perfect phone (same stamps)."""
    motion = SCENARIOS[name].motion()
    perfect = PhoneModel(accel_bias=(0.0, 0.0, 0.0), gyro_bias=(0.0, 0.0, 0.0),
                         accel_noise=0.0, gyro_noise=0.0, accel_digit=1e-12,
                         gyro_digit=1e-12)
    rec = merge_streams(read_motion(motion, perfect, sampling), 'perfect')
    np.testing.assert_array_equal(rec.stamp_ns, stamps)
    out = integrate(algorithm, *_body_inputs(rec, first, algorithm, (0.0, 0.0, 0.0)))
    truth = truth_at(motion, rec.stamp_ns[first + 1:], sampling.motion_start_ns)
    return np.stack([out['x'] - truth.x, out['y'] - truth.y], -1)


def _body_inputs(rec: object, first: int, algorithm: int, bias: tuple[float, float, float]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return dt (s), a_fwd, a_left (m/s²), w_z (rad/s) after sample ``first``, less ``bias``."""
    m = axis_map(_plain_config(algorithm).forward_axis)
    dt = np.diff(rec.stamp_ns[first:]) * 1e-9
    a_fwd, a_left = m.to_body(rec.accel[first + 1:, 0], rec.accel[first + 1:, 1])
    return dt, a_fwd - bias[0], a_left - bias[1], rec.gyro[first + 1:, 2] - bias[2]


def _propagate(model: NoiseModel, dt: np.ndarray, a_fwd: np.ndarray, a_left: np.ndarray,
               w_z: np.ndarray) -> tuple[np.ndarray, OdometryCovariance, np.ndarray]:
    """
    Return after each sample: the position (N, 2), the published covariance, and P's pose block.

    P holds no timing term (it is added on publishing), so its block is the covariance of the
    model without it: the stochastic part alone.
    """
    algo = ALGORITHMS[model.algorithm]()
    cov = ErrorCovariance(model)
    xy, published, blocks = [], [], []
    for h, af, al, w in zip(dt.tolist(), a_fwd.tolist(), a_left.tolist(), w_z.tolist()):
        s = algo.step(h, af, al, w)
        published.append(cov.step(h, s, af, al))
        blocks.append(cov.p[:3, :3].copy())
        xy.append((s.x, s.y))
    return np.array(xy), _as_arrays(published), np.array(blocks)


def _nees(err: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Return eᵀ·P⁻¹·e per row of ``err`` (N, 2) and ``cov`` (N, 2, 2)."""
    return np.einsum('ni,nij,nj->n', err, np.linalg.inv(cov), err)


def _simulated_nees(name: str, algorithms: tuple[int, ...]) -> dict[str, np.ndarray]:
    """
    Return per algorithm the NEES (runs x moments) of the position on seeded simulations.

    'raw <a>': the full model against the truth; 'random <a>': the model without the timing
    term against the error less the noise-free run's (the stochastic part alone).
    """
    dur = SCENARIOS[name].motion().duration
    out: dict[str, list] = {}
    det: dict[tuple[int, int], np.ndarray] = {}
    for seed in SEEDS:
        sampling = Sampling(seed=seed)
        run = simulate_scenario(name, sampling)
        rec = run.recording
        for alg in algorithms:
            result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, _plain_config(alg))
            b = result.biases[0]
            first = int(np.searchsorted(rec.stamp_ns, b.end_ns))
            window = slice(int(np.searchsorted(rec.stamp_ns, b.start_ns)), first + 1)
            m = axis_map(_plain_config(alg).forward_axis)
            a_fwd, a_left = m.to_body(rec.accel[window, 0], rec.accel[window, 1])
            model = from_samples(a_fwd, a_left, rec.gyro[window, 2], alg)
            inputs = _body_inputs(rec, first, alg, (b.a_fwd, b.a_left, b.w_z))
            est, cov, random = _propagate(model, *inputs)
            tr = result.trajectory
            np.testing.assert_allclose(tr.x[1:], est[:, 0], atol=1e-9)  # the pipeline's own
            stamps = rec.stamp_ns[first + 1:]
            truth = run.truth
            idx = np.searchsorted(truth.stamp_ns, stamps)
            np.testing.assert_array_equal(truth.stamp_ns[idx], stamps)
            err = np.stack([est[:, 0] - truth.x[idx], est[:, 1] - truth.y[idx]], -1)
            if (alg, first) not in det:
                det[alg, first] = _noise_free_error(name, sampling, first, alg, rec.stamp_ns)
            when = sampling.motion_start_ns + np.round(
                np.arange(1, MOMENTS + 1) / MOMENTS * dur * 1e9).astype(np.int64)
            k = np.minimum(np.searchsorted(stamps, when), stamps.shape[0] - 1)
            published = OdometryCovariance(*(np.asarray(v)[1:] for v in tr.cov))
            for key, p, e in ((f'raw {alg}', cov.pose_matrix(), err[k]),
                              (f'random {alg}', random, err[k] - det[alg, first][k]),
                              (f'pipeline {alg}', published.pose_matrix(), err[k])):
                out.setdefault(key, []).append(_nees(e, p[k, :2, :2]))
    return {key: np.array(v) for key, v in out.items()}


@pytest.fixture(scope='module')
def loop_nees() -> dict[str, np.ndarray]:
    """Return the NEES of the 'loop' scenario (smooth turns) for Algorithms 1, 2 and 3."""
    return _simulated_nees('loop', (1, 2, 3))


@pytest.fixture(scope='module')
def lego_nees() -> dict[str, np.ndarray]:
    """Return the NEES of the 'lego-inner' scenario (curvature steps) for Algorithms 1, 3."""
    return _simulated_nees('lego-inner', (1, 3))


def _report(nees: dict[str, np.ndarray], key: str) -> np.ndarray:
    """Return the mean NEES per moment over the runs, printed for ``pytest -s``."""
    mean = nees[key].mean(axis=0)
    print(f'mean NEES {key}: ' + ' '.join(f'{v:.2f}' for v in mean))
    return mean


def _in_band(mean: np.ndarray) -> bool:
    """Return True when every moment's mean NEES lies in the band for len(SEEDS) runs."""
    low, high = nees_band(len(SEEDS))
    return bool(np.all((mean >= low) & (mean <= high)))


@pytest.mark.parametrize('algorithm', [1, 3])
def test_nees_on_the_loop_lies_in_the_chi_square_band(loop_nees: dict, algorithm: int) -> None:
    """
    The consistency check: the loop, no tilt shift, no jitter, 50 seeds, 10 moments.

    'raw': the published covariance against the truth. 'random': without the timing term,
    against the error less that of a perfect phone (the stochastic part alone).
    """
    assert _in_band(_report(loop_nees, f'raw {algorithm}'))
    assert _in_band(_report(loop_nees, f'random {algorithm}'))
    # What the node and track publish (the rest window's biases and noise, RestBias).
    assert _in_band(_report(loop_nees, f'pipeline {algorithm}'))


def test_algorithm_2_covariance_on_the_loop_stays_within_a_known_factor(loop_nees: dict) -> None:
    """
    Algorithm 2, linearised (its heading is the velocity's direction): a bounded overconfidence.

    Its heading error grows with the velocity error, which the linearisation follows only to
    first order: early in the motion, at low speed, the mean NEES of the published position
    covariance reaches about 13 (2 expected), falling into the band by the end of the loop.
    No chi-square band is claimed; the bound guards against worse (at most 8 times the band's
    top at every moment, in the band at the last), and against a covariance needlessly wide
    (mean over the moments at least a tenth of the 2 expected).
    """
    low, high = nees_band(len(SEEDS))
    mean = _report(loop_nees, 'pipeline 2')
    assert np.all(mean <= 8.0 * high)
    assert low <= mean[-1] <= high
    assert mean.mean() >= 0.2


@pytest.mark.parametrize('algorithm', [1, 3])
def test_nees_of_the_random_part_on_the_lego_track(lego_nees: dict, algorithm: int) -> None:
    """
    The LEGO track: the stochastic part fits on average; the raw error is not all noise.

    Its curvature steps make the yaw rate (and the centripetal acceleration) jump between two
    samples; integrated from samples, each jump leaves a heading error of up to dt·Δw (about
    4 mrad here), a deterministic error of up to 15 mm that no sensor noise explains: the raw
    NEES of Algorithm 1 reaches 5 at some moments. Checked here: the stochastic part's NEES
    averaged over the moments (the per-moment criterion holds for about 3 in 4 blocks of 50
    seeds of a consistent model, the moments being tested jointly), and that the raw NEES is
    never below the band (the covariance is not needlessly wide).
    """
    low, high = nees_band(len(SEEDS))
    assert low <= _report(lego_nees, f'random {algorithm}').mean() <= high
    assert np.all(_report(lego_nees, f'raw {algorithm}') >= low)


def _published_nees(name: str, cfg: TrackerConfig, seeds: range) -> np.ndarray:
    """Return the NEES (runs x moments) of the published position of ``cfg`` on ``name``."""
    dur = SCENARIOS[name].motion().duration
    rows = []
    for seed in seeds:
        sampling = Sampling(seed=seed)
        run = simulate_scenario(name, sampling)
        rec = run.recording
        tr = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, cfg).trajectory
        when = sampling.motion_start_ns + np.round(
            np.arange(1, MOMENTS + 1) / MOMENTS * dur * 1e9).astype(np.int64)
        k = np.minimum(np.searchsorted(tr.stamp_ns, when), len(tr) - 1)
        idx = np.searchsorted(run.truth.stamp_ns, tr.stamp_ns[k])
        err = np.stack([tr.x[k] - run.truth.x[idx], tr.y[k] - run.truth.y[idx]], -1)
        rows.append(_nees(err, tr.cov.pose_matrix()[k, :2, :2]))
    return np.array(rows)


@pytest.mark.parametrize('algorithm', [1, 3])
def test_nees_on_the_loop_with_tilt_tracking(algorithm: int) -> None:
    """
    Tilt tracking keeps the published position consistent on the loop.

    It integrates the gyro's x/y noise and bias error into a tilt error; the rows it adds to
    the covariance hold it (no stops, the phone level: all of that tilt error is error).
    """
    cfg = replace(_plain_config(algorithm), tilt_tracking=True)
    assert _in_band(_report({'tilt': _published_nees('loop', cfg, SEEDS)}, 'tilt'))


def _stop_and_go_nees(algorithm: int, tilt: bool = False) -> np.ndarray:
    """
    Return the NEES (runs x moments) of the published position on ``stopgo``, zupt on.

    The node's defaults: stops are detected, the velocity zeroed, the biases refined and the
    pose corrected at each; the covariance collapses its velocity there and restarts its
    biases when a stop ends. Moments are spread over the whole motion, stops included.
    """
    dur = SCENARIOS['stopgo'].motion().duration
    cfg = TrackerConfig(algorithm=algorithm, tilt_tracking=tilt)
    assert cfg.zupt
    rows = []
    for seed in STOP_AND_GO_SEEDS:
        sampling = Sampling(seed=seed)
        run = simulate_scenario('stopgo', sampling)
        rec = run.recording
        result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, cfg)
        assert result.counters.stops >= 3, result.stops
        tr = result.trajectory
        when = sampling.motion_start_ns + np.round(
            np.arange(1, MOMENTS + 1) / MOMENTS * dur * 1e9).astype(np.int64)
        k = np.minimum(np.searchsorted(tr.stamp_ns, when), len(tr) - 1)
        idx = np.searchsorted(run.truth.stamp_ns, tr.stamp_ns[k])
        np.testing.assert_array_equal(run.truth.stamp_ns[idx], tr.stamp_ns[k])
        err = np.stack([tr.x[k] - run.truth.x[idx], tr.y[k] - run.truth.y[idx]], -1)
        rows.append(_nees(err, tr.cov.pose_matrix()[k, :2, :2]))
    return np.array(rows)


@pytest.mark.parametrize('tilt', [False, True], ids=['level', 'tilt'])
@pytest.mark.parametrize('algorithm', [1, 3])
def test_nees_stop_and_go_with_zupt(algorithm: int, tilt: bool) -> None:
    """With stops detected and applied, the published covariance stays consistent: 1 to 4."""
    mean = _stop_and_go_nees(algorithm, tilt).mean(axis=0)
    print(f'mean NEES stop-and-go {algorithm}: ' + ' '.join(f'{v:.2f}' for v in mean))
    assert 1.0 <= mean.mean() <= 4.0
