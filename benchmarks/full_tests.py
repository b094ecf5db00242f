"""
The full sets of the tests CI samples: every fuzz example, whole recordings, every pair.

CI (``make test``) fuzzes each export with a derandomized sample of the examples, pushes the
first 32 s of the long Sensor Logger recording (and 5 s for the sign flip) through the bridge,
one stamps mode per phyphox recording, and checks the simulated hand pushes' tilt and
vibration on three of their ten seeds (the tests marked ``full`` are deselected). This
runs those test files with ``$IMU_PLANAR_ODOM_FULL_TESTS`` set: all of it, a few minutes.
The real recordings are read from ``$IMU_PLANAR_ODOM_REAL_DATA``, else from
``../shared/data/real`` beside the checkout when it exists (as ``.ci/run`` does); without them
those tests are skipped. Exit code: pytest's.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]

#: The test files whose full sets CI samples.
FILES = ('test/test_fuzz_readers.py', 'test/test_bridge_node.py', 'test/test_sim_handpush.py')


def main() -> int:
    """Run the full sets; return pytest's exit code."""
    env = dict(os.environ, IMU_PLANAR_ODOM_FULL_TESTS='1')
    real = ROOT.parent / 'shared' / 'data' / 'real'
    if not env.get('IMU_PLANAR_ODOM_REAL_DATA') and real.is_dir():
        env['IMU_PLANAR_ODOM_REAL_DATA'] = str(real)
    print(f'real recordings: {env.get("IMU_PLANAR_ODOM_REAL_DATA") or "none (skipped)"}',
          flush=True)
    return subprocess.call([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                            *FILES], cwd=ROOT, env=env)


if __name__ == '__main__':
    sys.exit(main())
