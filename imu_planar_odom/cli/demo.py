"""
``demo``: the tracker node on a synthetic phone recording, with ground truth (``make demo``).

A phone lies still for 2 s, then rides a closed rounded square of 1 m straight sides (four
left turns) and stops, read at 100 Hz with iPhone-4-like biases and noise from a seeded
generator: the bag ``bags/demo_loop`` that the project carries (``simulate loop``). Its
messages are published over DDS to a real ``tracker`` node in this process (Algorithm 1); the
demo prints the node's calibration, final pose and path length against the truth, compares
Algorithm 2 run offline on the same samples, and draws the trajectories as PNGs.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from imu_planar_odom.cli.simulate import PHONE_ERRORS, simulate_recording

DEMO_BAG = Path('bags/demo_loop')
DEMO_SEED = 2026


def run(bag: Path, out: Path, plot: bool) -> int:
    """Run the demo; return an exit code."""
    from imu_planar_odom.core.config import TrackerConfig
    from imu_planar_odom.core.offline import track_arrays
    from imu_planar_odom.io.bag_reader import read_imu_bag
    from imu_planar_odom.io.errors import IoError
    from imu_planar_odom.ros.loopback import run_node_on_recording
    import numpy as np

    sim, truth = simulate_recording('loop', seed=DEMO_SEED)
    if bag.exists():
        try:
            rec = read_imu_bag(bag).recording
        except IoError as err:
            print(f'error: {err}', file=sys.stderr)
            return 2
        same = (np.array_equal(rec.stamp_ns, sim.stamp_ns)
                and np.array_equal(rec.accel, sim.accel) and np.array_equal(rec.gyro, sim.gyro))
        if not same:
            print(f'error: {bag} is not the simulated loop (seed {DEMO_SEED}); regenerate it '
                  f'with: simulate loop -o {bag} --force', file=sys.stderr)
            return 2
        print(f'demo: reading {bag}')
    else:
        print(f'demo: {bag} not found (installed package?): simulating it in memory')
        rec = sim
    print(f'demo: synthetic phone recording: {len(rec)} samples at {rec.rate_hz:.0f} Hz over '
          f'{rec.duration_s:.1f} s; 2.0 s rest, then a closed rounded square of 1 m '
          f'straight sides (true path {truth.d[-1]:.3f} m), phone +y forward')
    run_ = run_node_on_recording(rec, {'algorithm': 1})
    if run_.bias is None:
        print('error: the node never calibrated', file=sys.stderr)
        return 1
    print(f'node: calibrated: {run_.bias.describe()}')
    true_b = PHONE_ERRORS
    print(f'      true biases: a_fwd={true_b.accel_bias[1]:+.5f} m/s², '
          f'a_left={-true_b.accel_bias[0]:+.5f} m/s², w_z={true_b.gyro_bias[2]:+.6f} rad/s')
    i = int(truth.stamp_ns.searchsorted(run_.stamp_ns[-1]))
    err = math.hypot(run_.x[-1] - truth.x[i], run_.y[-1] - truth.y[i])
    true_yaw = math.degrees(math.remainder(truth.yaw[i], 2 * math.pi))
    print(f'node: final pose x={run_.x[-1]:+.3f} m, y={run_.y[-1]:+.3f} m, '
          f'yaw={math.degrees(run_.yaw[-1]):+.1f} deg (truth x={truth.x[i]:+.3f} m, '
          f'y={truth.y[i]:+.3f} m, yaw={true_yaw:+.1f} deg): error {err:.3f} m')
    print(f'node: path length d={run_.d:.3f} m (truth {truth.d[-1]:.3f} m); '
          f'{len(run_.stamp_ns)} Odometry messages; last Path holds {run_.path_poses} poses')
    offline = {}
    for alg in (1, 2):
        tr = track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                          TrackerConfig(algorithm=alg)).trajectory
        idx = truth.stamp_ns.searchsorted(tr.stamp_ns)
        offline[alg] = (tr, float(np.hypot(tr.x - truth.x[idx], tr.y - truth.y[idx]).max()))
    same = float(np.hypot(offline[1][0].x - run_.x, offline[1][0].y - run_.y).max())
    print(f'offline: Algorithm 1 matches the node to {same:.1e} m; worst error Algorithm 1 '
          f'{offline[1][1]:.3f} m, Algorithm 2 (accelerometer only) {offline[2][1]:.3f} m')
    if plot:
        from imu_planar_odom.viz.plots import plot_tracks, Track
        tracks = [
            Track('ground truth', truth.stamp_ns, truth.x, truth.y, truth.yaw, truth.v, 'k:'),
            Track('Algorithm 1 (node: accel + gyro)', offline[1][0].stamp_ns, run_.x, run_.y,
                  offline[1][0].yaw, offline[1][0].v),
            Track('Algorithm 2 (accel only)', offline[2][0].stamp_ns, offline[2][0].x,
                  offline[2][0].y, offline[2][0].yaw, offline[2][0].v, '--'),
        ]
        for f in plot_tracks(tracks, out, 'demo: rounded square, 1 m sides'):
            print(f'wrote {f}')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the demo."""
    parser = argparse.ArgumentParser(
        prog='demo', description=__doc__.split('\n\n')[1].replace('\n', ' '),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--bag', type=Path, default=DEMO_BAG,
                        help='the carried demo bag (simulated in memory when absent)')
    parser.add_argument('--out', type=Path, default=Path('out/demo'),
                        help='folder for the PNG plots')
    parser.add_argument('--no-plot', action='store_true', help='skip the PNG plots')
    args = parser.parse_args(argv)
    return run(args.bag, args.out, not args.no_plot)


if __name__ == '__main__':
    sys.exit(main())
