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
import pytest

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


def run_side_by_side(commands: list[list[str]]) -> list[subprocess.CompletedProcess]:
    """Run ``commands`` as processes at the same time; return each one's outcome, in order."""
    procs = [subprocess.Popen(c, env=dict(os.environ), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for c in commands]
    done = []
    try:
        for c, proc in zip(commands, procs):
            out, err = proc.communicate(timeout=60)
            done.append(subprocess.CompletedProcess(c, proc.returncode, out, err))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return done


def test_tracker_process_exits_with_one_line_on_bad_parameters() -> None:
    cases = [(('-p', 'algorithm:=4'), 'algorithm'), (('-p', 'forward_axis:=z'), 'forward_axis'),
             (('-p', 'publish_tf:=true'), 'tf2_ros')]
    outs = run_side_by_side([[sys.executable, '-m', 'imu_planar_odom.cli.tracker', '--ros-args',
                              '--params-file', str(CONFIG), *args] for args, _ in cases])
    for (_, what), out in zip(cases, outs):
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: ') and what in lines[0]
        assert 'Traceback' not in out.stdout + out.stderr


BRIDGE_CONFIG = CONFIG.parent / 'phone_bridge.yaml'


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_phone_bridge_process_publishes_a_push_and_exits_0_on_sigint(
        ros_context: object) -> None:
    import signal
    import time

    from imu_planar_odom.ros.loopback import RELIABLE_ALL
    from push_client import imu_batch, post
    from sensor_msgs.msg import Imu

    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'imu_planar_odom.cli.phone_bridge', '--ros-args',
         '--params-file', str(BRIDGE_CONFIG), '-p', f'port:={port}', '-p', 'qos:=reliable',
         '-p', 'stamps:=phone_raw', '-r', 'imu:=/phone/imu'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    h = Loopback(ros_context)
    got: list[Imu] = []
    h.node.create_subscription(Imu, '/phone/imu', got.append, RELIABLE_ALL)
    try:
        h.spin_until(lambda: h.node.count_publishers('/phone/imu') >= 1, 'the bridge')
        sent: list[int] = []

        def push_until_heard() -> bool:
            # The bridge may not have matched our subscription yet, or matched it in the
            # middle of a batch: push a new batch every 0.3 s until 19 samples came back.
            if len(got) >= 19:
                return True
            if not sent or time.monotonic() - sent[-1] > 0.3:
                k, t0 = len(sent), time.time_ns()
                sent.append(time.monotonic())
                stamps.update(t0 + i * 10_000_000 + 3_000_000 for i in range(20))  # gyroscope
                try:
                    status = post(port, imu_batch(t0, 20, k))[0]
                except ConnectionRefusedError:
                    # The publisher is up before the HTTP server listens: try again in 0.3 s.
                    return False
                assert status == 200
            return False

        stamps: set[int] = set()
        h.spin_until(push_until_heard, '19 merged samples')
        assert all(stamp_to_ns(m.header.stamp) in stamps for m in got)  # phone_raw: untouched
        assert got[0].header.frame_id == 'imu_link'
    finally:
        h.close()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out and 'listening on http://127.0.0.1:' in out


@pytest.mark.slow
def test_phone_bridge_process_exits_with_one_line_on_bad_parameters(tmp_path: Path) -> None:
    cases = [(('-p', 'bind_address:=0.0.0.0'), 'token'), (('-p', 'source:=bluetooth'), 'source'),
             (('-p', 'token_file:=' + str(tmp_path / 'none')), 'token_file')]
    outs = run_side_by_side([[sys.executable, '-m', 'imu_planar_odom.cli.phone_bridge',
                              '--ros-args', '--params-file', str(BRIDGE_CONFIG), *args]
                             for args, _ in cases])
    for (_, what), out in zip(cases, outs):
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('error: ') and what in lines[0], lines
        assert 'Traceback' not in out.stdout + out.stderr
