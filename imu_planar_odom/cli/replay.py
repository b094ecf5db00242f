"""
``replay``: publish a bag's ``sensor_msgs/Imu`` messages on ``imu`` with their original timing.

``ros2 bag play`` needs rosbag2; this needs only the PyPI wheels. Timing follows the bag's log
(receive) times scaled by ``--rate``; the messages keep their recorded header stamps, which
is what the tracker integrates. ``--rate 0`` is lossless and as fast as the subscriber takes
the messages: reliable, keep all, started once a subscription has matched, in windows that
wait for every message to be acknowledged.

Like a node, it ends cleanly on Ctrl-C (SIGINT) or SIGTERM: playback stops, rclpy shuts down,
one line says how many messages were published, and the exit code is 0. rclpy's own signal
handlers are left out (they would invalidate the context under a running ``publish``); the
signals arrive as KeyboardInterrupt and :class:`~imu_planar_odom.io.errors.TerminatedError`
instead (:func:`~imu_planar_odom.io.signals_and_staging.signals_raise`).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
import sys
import time

from imu_planar_odom.cli.progress import Progress
from imu_planar_odom.io.signals_and_staging import (
    forget_unhandled_interrupt, ignore_signals, INTERRUPTS, signal_name, signals_deferred,
    signals_raise)

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2

_DESCRIPTION = """\
Publish the sensor_msgs/Imu messages of a rosbag2 bag (directory or .mcap) on the topic
`imu` (remap with --ros-args -r imu:=/phone/imu), keeping their header stamps.

  --rate R > 0   original timing (bag log times) scaled by R; reliable, keep last 100
                 (works with best-effort and reliable subscribers)
  --rate 0       as fast as the subscriber takes them, without loss: reliable, keep all,
                 after a subscription matched, waiting for acknowledgements; pair it with
                 the tracker's imu_qos:=reliable
"""

_EPILOG = """\
examples:
  replay walk_bag --rate 1
  replay walk_bag --rate 0 --ros-args -r imu:=/phone/imu
  ros2 run imu_planar_odom tracker --ros-args -p imu_qos:=reliable   # in another shell

exit codes: 0 replayed, or stopped by Ctrl-C (SIGINT) or SIGTERM (one line says how many
messages were published); 1 the replay failed (--rate 0 without a subscriber or into a
best-effort one, messages not acknowledged); 2 bad arguments, --ros-args or bag.
"""

ACK_WINDOW = 5000

#: Longest single wait for acknowledgements, s: a signal is handled between two waits.
ACK_SLICE_S = 0.1


@dataclass
class Played:
    """
    How far a replay got, for the line printed when it is stopped.

    :param sent: messages published so far.
    :param total: messages in the bag (None until it has been read).
    :param quiet: ``--quiet`` was given (known once the arguments are parsed).
    """

    sent: int = 0
    total: int | None = None
    quiet: bool = False


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``replay`` (ROS arguments are stripped before)."""
    parser = argparse.ArgumentParser(prog='replay', description=_DESCRIPTION, epilog=_EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', type=Path, metavar='BAG', help='rosbag2 directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor; 0 = lossless, as fast as possible '
                             '(default: %(default)s)')
    parser.add_argument('--topic', metavar='BAG_TOPIC',
                        help="the bag's Imu topic, when it holds several")
    parser.add_argument('--wait', type=float, default=10.0, metavar='S',
                        help='seconds to wait for a subscriber before starting; with --rate 0 '
                             'no subscriber is an error (default: %(default)s)')
    parser.add_argument('--quiet', action='store_true', help='print only errors')
    return parser


def _messages(bag: object) -> Iterator:
    """Yield one Imu message per sample of ``bag`` (an :class:`ImuBag`), built on demand."""
    from imu_planar_odom.ros.conversions import imu_messages

    cov = bag.covariances
    return imu_messages(bag.recording, bag.frame_id, cov.accel.ravel(), cov.gyro.ravel(),
                        cov.orientation.ravel())


def lossy_subscribers(node: object, topic: str) -> list[str]:
    """
    Return the matched subscriptions on ``topic`` that can lose messages, described.

    Best-effort subscriptions drop what they cannot take; reliable keep-last ones overwrite
    unread messages once their queue is full. ``--rate 0`` needs reliable keep-all.
    """
    from rclpy.qos import QoSHistoryPolicy, QoSReliabilityPolicy

    lossy = []
    for info in node.get_subscriptions_info_by_topic(topic):
        qos = info.qos_profile
        if qos.reliability == QoSReliabilityPolicy.BEST_EFFORT:
            lossy.append(f'{info.node_namespace.rstrip("/")}/{info.node_name} (best effort)')
        elif qos.history == QoSHistoryPolicy.KEEP_LAST:
            lossy.append(f'{info.node_namespace.rstrip("/")}/{info.node_name} (keep last '
                         f'{qos.depth})')
    return lossy


def _wait_for_subscriber(pub: object, wait_s: float) -> bool:
    """Return True once ``pub`` has a matched subscription, False after ``wait_s``."""
    deadline = time.monotonic() + wait_s
    while pub.get_subscription_count() < 1:
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)
    return True


def _all_acked(pub: object, timeout_s: float) -> bool:
    """Return True once every message ``pub`` sent is acknowledged, False after ``timeout_s``."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        # Short waits: a wait blocks in C, where Python cannot run the signal handlers.
        if pub.wait_for_all_acked(Duration(seconds=max(0.0, min(ACK_SLICE_S, left)))):
            return True
        if left <= ACK_SLICE_S:
            return False


def play(node: object, bag: object, rate: float, wait_s: float, quiet: bool,
         played: Played | None = None) -> int:
    """
    Publish every message of ``bag`` from ``node``; return the exit code.

    :param played: counts the messages published as they go (for an interrupted replay).
    """
    from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
    from sensor_msgs.msg import Imu

    lossless = rate == 0.0
    if lossless:
        qos = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                         reliability=QoSReliabilityPolicy.RELIABLE)
    else:
        qos = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=100,
                         reliability=QoSReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Imu, 'imu', qos)
    n = len(bag.recording)
    topic = pub.topic_name
    if not _wait_for_subscriber(pub, wait_s):
        if lossless:
            print(f'error: no subscriber on {topic} within {wait_s:g} s (--wait); with --rate 0 '
                  'replay waits for one so nothing is lost', file=sys.stderr)
            return EXIT_FAILURE
        if not quiet:
            print(f'warning: no subscriber on {topic} after {wait_s:g} s; publishing anyway',
                  file=sys.stderr)
    if lossless:
        lossy = lossy_subscribers(node, topic)
        best_effort = [d for d in lossy if 'best effort' in d]
        if best_effort:
            print(f'error: --rate 0 is lossless only into reliable subscriptions, but '
                  f'{", ".join(best_effort)} on {topic} is best effort (start the tracker with '
                  '-p imu_qos:=reliable)', file=sys.stderr)
            return EXIT_FAILURE
        if lossy and not quiet:
            print(f'warning: {", ".join(lossy)} on {topic} may drop messages it does not take '
                  'in time', file=sys.stderr)
    log = bag.log_time_ns
    ack_s = 60.0
    played = played if played is not None else Played()
    played.total = n
    sent = 0
    t_wall0 = time.monotonic()
    with Progress(f'replaying {bag.topic} -> {topic}', quiet=quiet) as progress:
        for i, m in enumerate(_messages(bag)):
            if not lossless:
                due = t_wall0 + (int(log[i]) - int(log[0])) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pub.publish(m)
            sent += 1
            played.sent = sent
            if lossless and sent % ACK_WINDOW == 0 and not _all_acked(pub, ack_s):
                print(f'error: the subscriber stopped acknowledging after {sent} of {n} '
                      'messages', file=sys.stderr)
                return EXIT_FAILURE
            progress(sent, n)
    # Reliable subscribers acknowledge; without this wait the tail of the replay would die
    # with the process. Best-effort subscribers owe no acknowledgement.
    if not _all_acked(pub, ack_s if lossless else 5.0):
        print(f'error: not every message was acknowledged ({n} sent)', file=sys.stderr)
        return EXIT_FAILURE
    if not quiet:
        took = time.monotonic() - t_wall0
        print(f'replayed {n} messages from {bag.topic} on {topic} in {took:.2f} s '
              f'(rate {"lossless" if lossless else f"{rate:g}x"})')
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """
    Run ``replay``; return 0, 1 on a failed replay, 2 on bad arguments or input.

    SIGINT and SIGTERM stop it: one ``replay: stopped by …`` line (unless ``--quiet``), rclpy
    shut down, and 0, as for a node.
    """
    played = Played()
    with signals_raise():
        try:
            return _main(argv, played)
        except INTERRUPTS as exc:
            ignore_signals()  # a second Ctrl-C changes nothing now
            forget_unhandled_interrupt()  # exit 0, not death by SIGINT (see there)
            if 'rclpy' in sys.modules:  # interrupted right after rclpy.init
                import rclpy
                rclpy.try_shutdown()
            if not played.quiet:
                total = f' of {played.total}' if played.total is not None else ''
                print(f'replay: stopped by {signal_name(exc)} after publishing {played.sent}'
                      f'{total} messages', flush=True)
            return EXIT_OK


def _main(argv: list[str] | None, played: Played) -> int:
    """Parse, read the bag and publish it; return the exit code. Interrupts propagate."""
    args_all = sys.argv if argv is None else ['replay', *argv]
    from rclpy.utilities import remove_ros_args

    parser = build_parser()
    try:
        args = parser.parse_args(remove_ros_args(args_all)[1:])
    except SystemExit as err:
        return err.code if isinstance(err.code, int) else EXIT_USAGE
    except RuntimeError as err:  # rclpy's RCLInvalidROSArgsError
        print(f'error: bad --ros-args: {" ".join(str(err).split())}', file=sys.stderr)
        return EXIT_USAGE
    played.quiet = args.quiet
    if args.rate < 0 or args.rate != args.rate:
        print(f'error: --rate must be >= 0, got {args.rate:g}', file=sys.stderr)
        return EXIT_USAGE
    from imu_planar_odom.io.bag_reader import read_imu_bag
    from imu_planar_odom.io.errors import IoError
    try:
        bag = read_imu_bag(args.bag, args.topic)
    except IoError as err:
        print(f'error: {err}', file=sys.stderr)
        return EXIT_USAGE

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    played.total = len(bag.recording)
    rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node('replay')
        return play(node, bag, args.rate, args.wait, args.quiet, played)
    finally:
        with signals_deferred():  # raised once rclpy is down
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
