"""
Cost of one Imu message through the real node (DDS, rclpy executor, Odometry out).

Runs the in-process loopback on a 1 kHz synthetic recording and prints the per-message cost
next to the core's per-sample cost measured in the same run, as a ratio: what the ROS glue
adds. Run with ``make benchmark``.
"""

from __future__ import annotations

import time

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.tracker import PlanarTracker
from imu_planar_odom.ros.loopback import run_node_on_recording
from imu_planar_odom.sim.phone import Sampling
from imu_planar_odom.sim.scenarios import simulate_scenario


def main() -> None:
    """Measure and print."""
    rec = simulate_scenario('straight', Sampling(rate_hz=1000.0)).recording
    n = len(rec)
    t0 = time.perf_counter()
    run = run_node_on_recording(rec)
    node_us = (time.perf_counter() - t0) / n * 1e6
    tracker = PlanarTracker(TrackerConfig())
    rows = list(zip(rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist()))
    t0 = time.perf_counter()
    for t, a, g in rows:
        tracker.step(t, *a, *g)
    core_us = (time.perf_counter() - t0) / n * 1e6
    print(f'node loopback: {n} Imu messages -> {len(run.stamp_ns)} Odometry; '
          f'{node_us:.0f} us/message end to end (feeder, DDS, node, collector on one core) vs '
          f'core step {core_us:.1f} us/sample: glue/core = {node_us / core_us:.0f}x; '
          f'max input rate on this path ~{1e6 / node_us:.0f} Hz')


if __name__ == '__main__':
    main()
