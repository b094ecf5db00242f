"""
``simulate``: write a synthetic phone recording of one of the paper's experiments as a bag.

The phone rests, then moves (a straight run, the paper's 22 cm bicycle wheel, a closed rounded
square), read at ``--rate`` Hz with iPhone-4-like biases and noise from a seeded generator.
The bag holds ``sensor_msgs/Imu`` on ``/imu``; ``--truth`` also writes the ground truth in
``track``'s CSV format (``t,x,y,yaw,v,d``), so a run can be scored.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from imu_planar_odom.sim.motion import circle, loop, Motion, SensorErrors, straight

EXIT_OK, EXIT_USAGE = 0, 2

#: iPhone 4 class sensors (paper, table 1): accelerometer bias within ±20 mg (about 6 mg on
#: the axes of motion here), a gyro bias of the order the paper measured (5e-3 rad/s).
PHONE_ERRORS = SensorErrors(accel_bias=(0.04, -0.06, 0.12), gyro_bias=(0.002, -0.001, 0.005),
                            accel_noise=0.012, gyro_noise=0.002)

SCENARIOS = {
    'loop': ('closed rounded square, 1 m straight sides, 0.4 m/s', lambda: loop(1.0, 0.4)),
    'straight': ('2 m straight run at 0.5 m/s', lambda: straight(0.5, 1.0, 3.0)),
    'wheel': ("the paper's bicycle wheel: r = 22 cm, ten turns at 1 m/s",
              lambda: circle(0.22, 1.0, 10.0)),
}


def scenario(name: str) -> Motion:
    """Return the motion of scenario ``name`` (see :data:`SCENARIOS`)."""
    return SCENARIOS[name][1]()


def simulate_recording(name: str, seed: int = 2026, rate_hz: float = 100.0,
                       rest_s: float = 2.0) -> tuple[object, object]:
    """Return (recording, truth) of scenario ``name``; deterministic for a given seed."""
    from imu_planar_odom.sim.motion import simulate
    return simulate(scenario(name), rate_hz=rate_hz, rest_s=rest_s, errors=PHONE_ERRORS,
                    seed=seed)


def command(name: str, out: Path, seed: int, rate_hz: float, rest_s: float,
            truth_csv: Path | None, force: bool) -> int:
    """Write the bag (and the truth); print ``error: …`` and return 2 on failure."""
    from imu_planar_odom.core.offline import Trajectory
    from imu_planar_odom.io.atomic import check_output
    from imu_planar_odom.io.bag_writer import write_imu_bag
    from imu_planar_odom.io.errors import IoError
    from imu_planar_odom.io.trajectory_csv import write_trajectory_csv
    import numpy as np

    rec, truth = simulate_recording(name, seed, rate_hz, rest_s)
    try:
        if truth_csv is not None:
            check_output(truth_csv, force)
        check_output(out, force)
        summary = write_imu_bag(out, rec, force=force)
        if truth_csv is not None:
            zeros = np.zeros(len(rec))
            write_trajectory_csv(truth_csv, Trajectory(
                stamp_ns=truth.stamp_ns, x=truth.x, y=truth.y, yaw=truth.yaw, v=truth.v,
                yaw_rate=zeros, d=truth.d, var_xy=zeros, var_yaw=zeros, var_v=zeros,
                var_yaw_rate=zeros,
                segment=zeros.astype(np.int64)), force=force)
    except IoError as err:
        print(f'error: {err}', file=sys.stderr)
        return EXIT_USAGE
    print(f'{name}: {SCENARIOS[name][0]}; {len(rec)} samples at {rate_hz:g} Hz, '
          f'{rest_s:g} s rest; wrote {summary.path}'
          + (f' and {truth_csv}' if truth_csv is not None else ''))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and write the recording; return the exit code."""
    parser = argparse.ArgumentParser(
        prog='simulate', description=__doc__.split('\n\n')[1].replace('\n', ' '),
        epilog='scenarios:\n' + '\n'.join(f'  {k:9s} {v[0]}' for k, v in SCENARIOS.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('scenario', choices=sorted(SCENARIOS), help='the experiment')
    parser.add_argument('-o', '--output', type=Path, required=True, metavar='OUT_BAG',
                        help='rosbag2 directory to create')
    parser.add_argument('--seed', type=int, default=2026, help='noise seed (default: 2026)')
    parser.add_argument('--rate', type=float, default=100.0, help='sample rate, Hz')
    parser.add_argument('--rest', type=float, default=2.0, help='rest before motion, s')
    parser.add_argument('--truth', type=Path, metavar='CSV',
                        help='also write the ground truth as t,x,y,yaw,v,d')
    parser.add_argument('--force', action='store_true', help='replace existing outputs')
    try:
        args = parser.parse_args(argv)
    except SystemExit as err:
        return err.code if isinstance(err.code, int) else EXIT_USAGE
    if not 1.0 <= args.rate <= 10000.0 or not 0.0 <= args.rest <= 600.0:
        print(f'error: --rate must be in [1, 10000] Hz and --rest in [0, 600] s, got '
              f'{args.rate:g} Hz and {args.rest:g} s', file=sys.stderr)
        return EXIT_USAGE
    return command(args.scenario, args.output, args.seed, args.rate, args.rest, args.truth,
                   args.force)


if __name__ == '__main__':
    sys.exit(main())
