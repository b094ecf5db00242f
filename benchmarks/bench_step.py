"""
Per-sample cost of the tracker pipeline and of its covariance recursion, flat over time.

For each algorithm (and the node's default, zupt on): the cost of one
:meth:`~imu_planar_odom.core.tracker.PlanarTracker.step` with the Odometry fill, early and late
in ten minutes at 1 kHz (flat = 1.00), and the cost of one
:meth:`~imu_planar_odom.core.covariance.ErrorCovariance.step` alone (goal <= 20 us per
sample). Prints what it measured in this run (a shared machine's speed drifts: the covariance
figure is the best of three passes). Run with ``make benchmark``.
"""

from __future__ import annotations

import sys
import time

from imu_planar_odom.core.algorithms import make_algorithm
from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.covariance import ErrorCovariance, NoiseModel
from imu_planar_odom.core.tracker import PlanarTracker
from imu_planar_odom.ros.conversions import SerializedOdometry
from imu_planar_odom.sim.motion import circle, SensorErrors, simulate
import numpy as np

ERRORS = SensorErrors(accel_bias=(0.04, -0.06, 0.12), gyro_bias=(0.002, -0.001, 0.005),
                      accel_noise=0.012, gyro_noise=0.002)
#: The covariance recursion's cost per sample, us.
GOAL_COVARIANCE_US = 20.0


def _per_sample_us(tracker: PlanarTracker, rows: list, odom: SerializedOdometry) -> float:
    """Return the mean cost of one step and Odometry fill, microseconds."""
    t0 = time.perf_counter()
    for t, a, g in rows:
        u = tracker.step(t, *a, *g)
        if u.state is not None:
            odom.fill(u.stamp_ns, u.state, u.cov)
    return (time.perf_counter() - t0) / len(rows) * 1e6


def _covariance_us(algorithm: int, n: int = 50_000) -> float:
    """Return the best of three mean costs of one covariance step, microseconds."""
    rng = np.random.default_rng(3)
    model = NoiseModel(sigma_a=0.012, sigma_w=0.002, se_a=1e-3, se_w=1e-4, algorithm=algorithm,
                       min_speed=0.01)
    dt = np.full(n, 0.001).tolist()
    a_fwd = rng.normal(0.0, 0.3, n).tolist()
    a_left = rng.normal(0.0, 0.3, n).tolist()
    w_z = (0.5 + rng.normal(0.0, 0.1, n)).tolist()
    algo = make_algorithm(algorithm)
    states = [algo.step(h, f, lft, w) for h, f, lft, w in zip(dt, a_fwd, a_left, w_z)]
    best = float('inf')
    for _ in range(3):
        cov = ErrorCovariance(model)
        step = cov.step
        t0 = time.perf_counter()
        for h, s, f, lft in zip(dt, states, a_fwd, a_left):
            step(h, s, f, lft)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def main() -> int:
    """Run the benchmarks and print the figures; return 1 when the goal is missed."""
    # Ten minutes at 1 kHz: the paper's wheel, spinning all the while.
    rec, _ = simulate(circle(0.22, 1.0, turns=430.0), rate_hz=1000.0, rest_s=2.0,
                      rest_after_s=0.0, errors=ERRORS, seed=1)
    rows = list(zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()))
    n = len(rows)
    chunk = 100_000
    ok = True
    for algorithm, zupt in ((1, True), (1, False), (2, False), (3, True)):
        tracker = PlanarTracker(TrackerConfig(algorithm=algorithm, zupt=zupt))
        odom = SerializedOdometry('odom', 'base_link')
        _per_sample_us(tracker, rows[:5000], odom)  # calibrate and warm up
        first = _per_sample_us(tracker, rows[5000:5000 + chunk], odom)
        last = _per_sample_us(tracker, rows[-chunk:], odom)
        print(f'algorithm {algorithm}, zupt {"on" if zupt else "off"}: {n} samples (10 min at '
              f'1 kHz); step+Odometry fill {first:.2f} us/sample in the first {chunk}, '
              f'{last:.2f} us in the last {chunk}: late/early = {last / first:.2f} (flat = '
              f'1.00); budget at 1 kHz: {first / 1000 * 100:.1f}% of one core')
    for algorithm in (1, 2, 3):
        us = _covariance_us(algorithm)
        met = us <= GOAL_COVARIANCE_US
        ok = ok and met
        print(f'covariance recursion, algorithm {algorithm}: {us:.2f} us/sample (goal <= '
              f'{GOAL_COVARIANCE_US:g}) {"met" if met else "MISSED"}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
