"""The ``tracker`` executable as its own process, fed over Fast DDS by this one."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.core.offline import track_arrays
from imu_planar_odom.ros.conversions import imu_messages, stamp_to_ns
from imu_planar_odom.ros.loopback import Loopback
from imu_planar_odom.sim.motion import loop, SensorErrors, simulate
import numpy as np

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'tracker.yaml'
ERRORS = SensorErrors(accel_bias=(0.05, -0.04, 0.1), gyro_bias=(0.001, -0.002, 0.006),
                      accel_noise=0.01, gyro_noise=0.002)


def test_tracker_process_turns_imu_stream_into_odometry(ros_context: object) -> None:
    rec, _ = simulate(loop(), errors=ERRORS, seed=8)
    expected = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, TrackerConfig()).trajectory
    proc = subprocess.Popen(
        [sys.executable, '-m', 'imu_planar_odom.cli.tracker', '--ros-args',
         '--params-file', str(CONFIG), '-p', 'imu_qos:=reliable', '-p', 'path_max_poses:=100',
         '-r', 'imu:=/phone/imu'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    h = Loopback(ros_context, imu_topic='/phone/imu')  # the tracker's remapped topic
    try:
        h.wait_matched()
        h.feed(imu_messages(rec), expect=lambda n: n >= len(expected))
        got = h.odom[-1]
        assert stamp_to_ns(got.header.stamp) == int(expected.stamp_ns[-1])
        assert np.hypot(got.pose.pose.position.x - expected.x[-1],
                        got.pose.pose.position.y - expected.y[-1]) < 1e-9
        h.spin_until(lambda: h.paths and h.paths[-1].header.stamp == got.header.stamp, 'path')
        assert 10 <= len(h.paths[-1].poses) <= 100
    finally:
        h.close()
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert 'calibrated: bias' in out


def test_tracker_process_exits_with_one_line_on_bad_parameters() -> None:
    for args, what in ([('-p', 'algorithm:=4'), 'algorithm'],
                       [('-p', 'forward_axis:=z'), 'forward_axis'],
                       [('-p', 'publish_tf:=true'), 'tf2_ros']):
        out = subprocess.run([sys.executable, '-m', 'imu_planar_odom.cli.tracker', '--ros-args',
                              '--params-file', str(CONFIG), *args], capture_output=True,
                             text=True, timeout=60, check=False)
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: ') and what in lines[0]
        assert 'Traceback' not in out.stdout + out.stderr
