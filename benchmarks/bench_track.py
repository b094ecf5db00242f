"""
``track`` on the one-hour bag against rosbags' own reading loop, measured in one run.

Each is a fresh process (interpreter start and imports included), timed on the wall clock;
the best of ``--repeat`` rounds is kept, so a neighbour's burst on a shared machine does not
count, and each round runs all four in turn (:func:`timing.best_interleaved`), so a drift of
the machine's speed reaches them alike. Printed, with the ratios against the goal (``track``
<= 4 x the deserialise loop; both forms loop over the node's per-sample pipeline):

- the rosbags deserialise loop: ``Reader`` + ``deserialize_cdr`` on every message;
- rosbags' raw iteration (``Reader.messages()``, no decoding): the floor of that loop;
- ``track --no-zupt`` (the paper's rest-window biases) writing ``traj.csv``;
- ``track`` with its defaults (zero-velocity updates), likewise.

The bag is :mod:`hour_data`'s (``csv2bag`` of the simulated one-hour phyphox export).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
import subprocess
import sys
import tempfile

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hour_data import hour_bag  # noqa: E402
from timing import best_interleaved  # noqa: E402

GOAL = 4.0

_DESERIALISE = """
import sys
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
ts = get_typestore(Stores.ROS2_JAZZY)
n = 0
with Reader(sys.argv[1]) as reader:
    for conn, t, raw in reader.messages():
        msg = ts.deserialize_cdr(raw, conn.msgtype)
        n += 1
print(n)
"""

_RAW = """
import sys
from rosbags.rosbag2 import Reader
n = 0
with Reader(sys.argv[1]) as reader:
    for conn, t, raw in reader.messages():
        n += 1
print(n)
"""


def run(cmd: list[str]) -> Callable[[], object]:
    """Return a call that runs ``cmd`` (it must succeed), its output dropped."""
    return lambda: subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def main(argv: list[str] | None = None) -> int:
    """Measure and print; return 1 when the goal is missed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cache', type=Path, default=Path('out/bench'),
                        help='where the one-hour export and bag are kept (default out/bench)')
    parser.add_argument('--minutes', type=float, default=60.0, help='length (default 60)')
    parser.add_argument('--repeat', type=int, default=3, help='runs of each (default 3)')
    args = parser.parse_args(argv)
    bag = hour_bag(args.cache, args.minutes)
    py = sys.executable
    track = str(Path(py).with_name('track'))
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / 'traj.csv')
        times = best_interleaved({
            'deser': run([py, '-c', _DESERIALISE, str(bag)]),
            'raw': run([py, '-c', _RAW, str(bag)]),
            'rest': run([track, str(bag), '-o', out, '--force', '--quiet', '--no-zupt']),
            'zupt': run([track, str(bag), '-o', out, '--force', '--quiet'])}, args.repeat)
        deser, raw, rest, zupt = (times[k] for k in ('deser', 'raw', 'rest', 'zupt'))
    print(f'track on a {args.minutes:g}-minute 100 Hz bag ({bag}), best of {args.repeat}, '
          'each a fresh process:')
    print(f'  rosbags Reader + deserialize_cdr loop  {deser:6.2f} s')
    print(f'  rosbags raw iteration (the floor)      {raw:6.2f} s  ({raw / deser:.2f} x the loop)')
    print(f'  track --no-zupt, traj.csv written      {rest:6.2f} s')
    print(f'  track (defaults: zupt)                 {zupt:6.2f} s')
    ok_rest, ok_zupt = rest / deser <= GOAL, zupt / deser <= GOAL
    print(f'track --no-zupt / rosbags deserialise loop: {rest / deser:.2f} '
          f'(goal <= {GOAL}) {"met" if ok_rest else "MISSED"}')
    print(f'track (defaults: zupt) / rosbags deserialise loop: '
          f'{zupt / deser:.2f} (goal <= {GOAL}) {"met" if ok_zupt else "MISSED"}')
    return 0 if ok_rest and ok_zupt else 1


if __name__ == '__main__':
    sys.exit(main())
