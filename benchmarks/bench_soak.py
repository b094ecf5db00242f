"""
The soak: an hour of 100 Hz input (360 000 samples) through the tracker in-process.

Prints, measured in this one run: messages sent and taken (``imu_qos: reliable``: none may be
lost), the Odometry count against the node's poses, the **flat cost** (CPU per sample of the
last 10 000 samples over that of the first 10 000 after calibration with the Path already at
its cap; goal <= 1.2) and the **flat memory** (resident memory at the end over that when the
Path reached its cap; goal <= 1.10). The one definition of both is
:mod:`soak_harness`. ``--minutes`` shortens it (the CI test runs 6 minutes and
checks counts and memory only).
"""

from __future__ import annotations

import argparse
import sys
import time

from soak_harness import FLAT_COST_MAX, FLAT_MEMORY_MAX, run_soak, SoakResult


def main(argv: list[str] | None = None) -> int:
    """Run the soak; print the figures; return 1 when a goal is missed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=60.0, help='length (default 60)')
    parser.add_argument('--path-max-poses', type=int, default=None,
                        help='the Path cap (default: the node default)')
    args = parser.parse_args(argv)
    params = {} if args.path_max_poses is None else {'path_max_poses': args.path_max_poses}
    start = time.monotonic()

    def progress(r: SoakResult) -> None:
        print(f'  {r.sent:7d} samples, {r.cpu_us[-1]:6.1f} us/sample, RSS '
              f'{r.rss[-1] / 2**20:6.1f} MiB, path capped: {r.cap_block is not None}',
              file=sys.stderr, flush=True)

    r = run_soak(args.minutes, params=params, progress=progress)
    wall = time.monotonic() - start
    ok = r.sent == r.received and r.odometry == r.odometry_expected
    print(f'soak {args.minutes:g} min at 100 Hz: {r.sent} Imu sent, {r.received} taken by the '
          f'node ({r.sent - r.received} lost), {r.odometry} Odometry for '
          f'{r.odometry_expected} poses; {wall:.0f} s wall')
    flat, mem = r.flat_ratio, r.memory_ratio
    first = r.first_block
    if flat is not None:
        print(f'flat cost: last 10k samples {r.cpu_us[-1]:.1f} us/sample / first 10k after '
              f'calibration with the Path capped (block {first}) {r.cpu_us[first]:.1f} = '
              f'{flat:.3f} (goal <= {FLAT_COST_MAX})')
        ok &= flat <= FLAT_COST_MAX
    else:
        print('flat cost: not measured (the Path never reached its cap, or too short)')
        ok = False
    if mem is not None:
        print(f'flat memory: RSS at the end {r.rss[-1] / 2**20:.1f} MiB / when the Path reached '
              f'its cap {r.rss[r.cap_block] / 2**20:.1f} MiB = {mem:.3f} (goal <= '
              f'{FLAT_MEMORY_MAX})')
        ok &= mem <= FLAT_MEMORY_MAX
    print(f'Path: {r.paths} published, {r.path_poses} poses in the last')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
