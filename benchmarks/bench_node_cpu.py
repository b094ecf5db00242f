"""
CPU per message of the live ``tracker`` process against a minimal relay node, at 1 kHz.

Three processes: this one feeds a 17 s stream at a steady 1 kHz (1.5 s rest, one circle of
0.5 m radius at 0.5 m/s, then at rest; simulated with the paper's iPhone 4 errors) over Fast DDS,
reliable and keep all; the ``tracker`` executable (default parameters but
``imu_qos:=reliable``) and :mod:`relay_node` (Imu in, the stamp copied into one Odometry,
published; ``rclpy.spin``) each take it. Prints the tracker's CPU per message over the relay's
next to the goal (``<= 1.1``) and the messages each received (none may be lost).

**How the CPU is counted.** A subscriber's CPU is its user + system time from
``/proc/<pid>/stat`` (every thread, the DDS ones included), read right before the first message
is published and again once the process has gone quiet after the last one (under 20 % of a
core over 0.1 s), divided by the messages sent. Start-up, discovery and the shutdown are left
out; what is counted is the work of taking, processing and publishing at 1 kHz, plus the
node's own timers while the stream runs (the tracker's Path and diagnostics belong to its
cost). The idle CPU of each process while it waits (1 s before the feed) is printed too.

**Both at once, by default.** Both subscribers are fed by the one feeder in the same 17 s,
so whatever else the machine does then (it is shared: other jobs, the CPU clock) weighs on
both alike, and the ratio of one run stands for the run. On two cores the three processes
fit: each subscriber takes about half a core and the feeder a third, so neither subscriber
waits for a core for long, and the CPU counted is the work done, not time spent waiting.
Fed one after the other instead (``--sequential``: each subscriber with a core to itself,
the order alternating between repeats), the ratio moves with the load of the machine between
the runs, which concurrent repeats share. The ratio printed is the median of the repeats' ratios.

The feeder sleeps to absolute deadlines on the monotonic clock (message ``i`` at
``t0 + i ms``) and publishes late messages at once rather than skipping them; its lateness
(mean, 99th percentile, max) is printed per run; the garbage collector is off while it
feeds. Exit 1 if any subscriber missed a message or did not exit cleanly, or the median
ratio is over the goal. Each run uses its
own DDS domain (``--domain-id``), so other nodes on the machine do not join in.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import gc
import os
from pathlib import Path
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray

#: The goal: the tracker's CPU per message over the relay's.
GOAL = 1.1
RATE_HZ = 1000.0
REST_S = 1.5
TOTAL_S = 17.0
HERE = Path(__file__).resolve().parent


@dataclass
class Run:
    """One subscriber process fed once: its CPU, what it got, how the feed kept time."""

    name: str
    cpu_s: float
    idle_cpu_per_s: float
    received: int | None
    sent: int
    returncode: int | None
    late_us: tuple[float, float, float]
    log: str

    @property
    def us_per_message(self) -> float:
        """Return the CPU per message sent, microseconds."""
        return self.cpu_s / self.sent * 1e6


def build_stream() -> tuple[list, int]:
    """Build the 17 s stream (1.5 s rest, one circle, at rest); return its Imu messages, n."""
    from imu_planar_odom.ros.conversions import fill_imu, new_imu
    from imu_planar_odom.sim.motion import circle, SensorErrors, simulate
    motion = circle(radius=0.5, v_max=0.5, turns=1.0, t_ramp=1.0)
    errors = SensorErrors(accel_bias=(0.04, -0.06, 0.12), gyro_bias=(0.002, -0.001, 0.005),
                          accel_noise=0.012, gyro_noise=0.002)
    rest_after = TOTAL_S - REST_S - motion.duration - 1.0 / RATE_HZ
    rec, _ = simulate(motion, rate_hz=RATE_HZ, rest_s=REST_S, rest_after_s=rest_after,
                      errors=errors, seed=1)
    msgs = [fill_imu(new_imu('imu_link'), t, a, g) for t, a, g in zip(
        rec.stamp_ns.tolist(), rec.accel.tolist(), rec.gyro.tolist())]
    return msgs, len(msgs)


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU of process ``pid`` (all its threads) so far, s."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def command(name: str) -> list[str]:
    """Return the command line of subscriber ``name`` (``tracker`` or ``relay``)."""
    if name == 'relay':
        return [sys.executable, str(HERE / 'relay_node.py')]
    exe = Path(sys.executable).parent / 'tracker'
    head = [str(exe)] if exe.exists() else [sys.executable, '-m', 'imu_planar_odom.cli.tracker']
    return head + ['--ros-args', '-p', 'imu_qos:=reliable']


class Feeder:
    """The feeding node: Imu publisher, and a /diagnostics listener for the tracker's count."""

    def __init__(self) -> None:
        """Start rclpy and create the node."""
        import rclpy
        from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
        from sensor_msgs.msg import Imu
        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node('imu_feeder')
        qos = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                         reliability=QoSReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(Imu, 'imu', qos)
        self.tracker_received: int | None = None
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        """Keep the tracker's ``received`` count."""
        for status in msg.status:
            if status.name.startswith('tracker:'):
                for kv in status.values:
                    if kv.key == 'received':
                        self.tracker_received = int(kv.value)

    def spin_for(self, seconds: float) -> None:
        """Run the callbacks for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=0.05)

    def wait_subscribers(self, count: int, timeout_s: float = 60.0) -> None:
        """Wait until ``count`` subscribers are matched to the Imu publisher."""
        end = time.monotonic() + timeout_s
        while self.pub.get_subscription_count() < count:
            if time.monotonic() > end:
                raise TimeoutError(f'{count} Imu subscriber(s) not matched in {timeout_s:g} s')
            self.rclpy.spin_once(self.node, timeout_sec=0.05)

    def feed(self, msgs: list) -> tuple[float, float, float]:
        """Publish ``msgs`` at 1 kHz to absolute deadlines; return lateness mean, p99, max, us."""
        publish = self.pub.publish
        period = int(round(1e9 / RATE_HZ))
        late = [0] * len(msgs)
        clock = time.monotonic_ns
        gc.collect()
        gc.freeze()  # the prebuilt messages: no full collection over them while feeding
        gc.disable()
        t0 = clock() + 2_000_000
        for i, m in enumerate(msgs):
            deadline = t0 + i * period
            now = clock()
            if now < deadline:
                time.sleep((deadline - now) * 1e-9)
                now = clock()
            late[i] = now - deadline
            publish(m)
        gc.enable()
        gc.unfreeze()
        late.sort()
        return (sum(late) / len(late) / 1e3, late[int(0.99 * (len(late) - 1))] / 1e3,
                late[-1] / 1e3)

    def close(self) -> None:
        """Destroy the node, shut rclpy down."""
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def wait_quiet(pids: list[int], timeout_s: float = 30.0) -> dict[int, float]:
    """Wait until every process uses < 20 % of a core over 0.1 s; return their CPU then, s."""
    end = time.monotonic() + timeout_s
    before = {p: cpu_seconds(p) for p in pids}
    while True:
        time.sleep(0.1)
        now = {p: cpu_seconds(p) for p in pids}
        if all(now[p] - before[p] < 0.02 for p in pids) or time.monotonic() > end:
            return now
        before = now


def stop(proc: subprocess.Popen, timeout_s: float = 15.0) -> int | None:
    """SIGINT ``proc`` and wait for it; kill it (and return None) if it does not exit."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


def feed_once(feeder: Feeder, msgs: list, names: list[str]) -> list[Run]:
    """Start the ``names`` subscribers, feed them the stream together, return their runs."""
    procs, logs = {}, {}
    for name in names:
        logs[name] = tempfile.TemporaryFile('w+')
        procs[name] = subprocess.Popen(command(name), stdout=logs[name],
                                       stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    try:
        feeder.tracker_received = None
        feeder.wait_subscribers(len(names))
        pids = [procs[n].pid for n in names]
        idle0 = {p: cpu_seconds(p) for p in pids}
        feeder.spin_for(1.0)  # discovery settles both ways; the idle cost
        start = {p: cpu_seconds(p) for p in pids}
        late = feeder.feed(msgs)
        end = wait_quiet(pids)
        if 'tracker' in names:
            deadline = time.monotonic() + 5.0
            while feeder.tracker_received != len(msgs) and time.monotonic() < deadline:
                feeder.rclpy.spin_once(feeder.node, timeout_sec=0.05)
    finally:
        codes = {n: stop(p) for n, p in procs.items()}
    runs = []
    for name in names:
        pid = procs[name].pid
        log = logs[name]
        log.seek(0)
        text = log.read()
        log.close()
        received = feeder.tracker_received if name == 'tracker' else None
        if name == 'relay':
            counts = [int(line.split()[1]) for line in text.splitlines()
                      if line.startswith('received ')]
            received = counts[-1] if counts else None
        runs.append(Run(name, end[pid] - start[pid], start[pid] - idle0[pid], received,
                        len(msgs), codes[name], late, text))
    return runs


def describe(r: Run) -> str:
    """Return one line about a run."""
    mean, p99, worst = r.late_us
    return (f'  {r.name:7s} {r.us_per_message:6.0f} us/message CPU ({r.cpu_s:.2f} s), idle '
            f'{r.idle_cpu_per_s * 100:.1f} % of a core; received {r.received}/{r.sent}; exit '
            f'{r.returncode}; feeder late mean {mean:.0f} us, p99 {p99:.0f} us, max '
            f'{worst:.0f} us')


def main(argv: list[str] | None = None) -> int:
    """Run the repeats, print each and the median ratio; return 1 on a loss or a missed goal."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=3, help='runs of each (default 3)')
    parser.add_argument('--sequential', action='store_true',
                        help='feed the tracker and the relay in turn (default: at once)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID of the runs (default: a random one in 120-219)')
    args = parser.parse_args(argv)
    domain = args.domain_id if args.domain_id is not None else random.randint(120, 219)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    msgs, n = build_stream()
    feeder = Feeder()
    ratios, ok = [], True
    per = {'tracker': [], 'relay': []}
    got = {'tracker': [], 'relay': []}
    try:
        for k in range(args.repeats):
            order = ['tracker', 'relay'] if k % 2 == 0 else ['relay', 'tracker']
            if not args.sequential:
                runs = feed_once(feeder, msgs, order)
            else:
                runs = [run for name in order for run in feed_once(feeder, msgs, [name])]
            by = {r.name: r for r in runs}
            for r in runs:
                print(describe(r), flush=True)
                per[r.name].append(r.us_per_message)
                got[r.name].append(r.received or 0)
                if r.received != r.sent or r.returncode != 0:
                    ok = False
                    print(f'  {r.name} missed messages or did not exit cleanly; its log:\n'
                          + r.log[-3000:], file=sys.stderr)
            ratio = by['tracker'].us_per_message / by['relay'].us_per_message
            ratios.append(ratio)
            print(f'repeat {k + 1}: tracker {by["tracker"].us_per_message:.0f} us / relay '
                  f'{by["relay"].us_per_message:.0f} us = {ratio:.3f}', flush=True)
    finally:
        feeder.close()
    mode = 'one after the other' if args.sequential else 'concurrently'
    t, r = statistics.median(per['tracker']), statistics.median(per['relay'])
    print(f'tracker CPU per message {t:.0f} us / relay {r:.0f} us = '
          f'{statistics.median(ratios):.2f} (goal <= {GOAL}; median of {len(ratios)} repeats, '
          f'{n} messages at {RATE_HZ:g} Hz, fed {mode}); received (fewest of the repeats) '
          f'{min(got["tracker"])}/{n} and {min(got["relay"])}/{n}')
    return 0 if ok and statistics.median(ratios) <= GOAL else 1


if __name__ == '__main__':
    sys.exit(main())
