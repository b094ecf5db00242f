"""The core imports neither rclpy nor any message package."""

import subprocess
import sys

BLOCKED = ('rclpy', 'sensor_msgs', 'nav_msgs', 'geometry_msgs', 'std_srvs', 'diagnostic_msgs',
           'builtin_interfaces', 'rosbags', 'mcap')

SCRIPT = f"""
import importlib, pkgutil, sys
for name in {BLOCKED!r}:
    sys.modules[name] = None  # any import of it now raises ImportError
import imu_planar_odom.core as core
for mod in pkgutil.iter_modules(core.__path__):
    importlib.import_module('imu_planar_odom.core.' + mod.name)
loaded = sorted(m for m in sys.modules if m.startswith('imu_planar_odom.core.'))
print(len(loaded))
"""


def test_core_imports_without_ros() -> None:
    out = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) >= 8
