"""
Per-sample cost of the tracker pipeline: flat over time, and batch against step.

Prints ratios measured in one run (these machines are shared and noisy: compare ratios, not
absolute times). Run with ``make benchmark``.
"""

from __future__ import annotations

import time

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.core.tracker import PlanarTracker
from imu_planar_odom.ros.conversions import fill_odometry, new_odometry
from imu_planar_odom.sim.motion import circle, SensorErrors, simulate

ERRORS = SensorErrors(accel_bias=(0.04, -0.06, 0.12), gyro_bias=(0.002, -0.001, 0.005),
                      accel_noise=0.012, gyro_noise=0.002)


def _per_sample_us(tracker: PlanarTracker, rows: list, odom: object | None) -> float:
    """Return the mean cost of one step (and Odometry fill), microseconds."""
    t0 = time.perf_counter()
    for t, a, g in rows:
        u = tracker.step(t, *a, *g)
        if odom is not None and u.state is not None:
            fill_odometry(odom, u.stamp_ns, u.state, u.var_xy, u.var_yaw, u.var_v, u.cov)
    return (time.perf_counter() - t0) / len(rows) * 1e6


def main() -> None:
    """Run the benchmarks and print the ratios."""
    # Ten minutes at 1 kHz: the paper's wheel, spinning all the while.
    rec, _ = simulate(circle(0.22, 1.0, turns=430.0), rate_hz=1000.0, rest_s=2.0,
                      rest_after_s=0.0, errors=ERRORS, seed=1)
    rows = list(zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()))
    n = len(rows)
    chunk = 100_000
    # The node's default (zupt on), the paper's method (zupt off), and the other algorithms.
    for algorithm, zupt in ((1, True), (1, False), (2, False), (3, True)):
        cfg = TrackerConfig(algorithm=algorithm, zupt=zupt)
        tracker = PlanarTracker(cfg)
        odom = new_odometry('odom', 'base_link')
        _per_sample_us(tracker, rows[:5000], odom)  # calibrate and warm up
        first = _per_sample_us(tracker, rows[5000:5000 + chunk], odom)
        last = _per_sample_us(tracker, rows[-chunk:], odom)
        t0 = time.perf_counter()
        track_arrays(rec.stamp_ns, rec.accel, rec.gyro, cfg)
        batch = (time.perf_counter() - t0) / n * 1e6
        form = 'streaming, as the node' if zupt else 'vectorised'
        print(f'algorithm {algorithm}, zupt {"on" if zupt else "off"}: {n} samples (10 min at '
              f'1 kHz); step+Odometry fill '
              f'{first:.2f} us/sample in the first {chunk}, {last:.2f} us in the last '
              f'{chunk}: late/early = {last / first:.2f} (flat = 1.00); track ({form}) '
              f'{batch:.3f} us/sample: step/batch = {first / batch:.1f}x; budget at 1 kHz: '
              f'{first / 1000 * 100:.1f}% of one core')


if __name__ == '__main__':
    main()
