"""
``replay``: publish a bag's ``sensor_msgs/Imu`` messages on ``imu`` with their original timing.

``ros2 bag play`` needs rosbag2; this needs only the PyPI wheels. Timing follows the bag's log
(receive) times scaled by ``--rate``; the messages keep their recorded header stamps, which
is what the tracker integrates. ``--rate 0`` is lossless and as fast as the subscriber takes
the messages: reliable, keep all, started once a subscription has matched, in windows that
wait for every message to be acknowledged.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path
import sys
import time

from imu_planar_odom.cli.progress import Progress

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_SIGINT = 0, 1, 2, 130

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
"""

ACK_WINDOW = 5000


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


def play(node: object, bag: object, rate: float, wait_s: float, quiet: bool) -> int:
    """Publish every message of ``bag`` from ``node``; return the exit code."""
    from rclpy.duration import Duration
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
    ack = Duration(seconds=60)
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
            if lossless and sent % ACK_WINDOW == 0 and not pub.wait_for_all_acked(ack):
                print(f'error: the subscriber stopped acknowledging after {sent} of {n} '
                      'messages', file=sys.stderr)
                return EXIT_FAILURE
            progress(sent, n)
    # Reliable subscribers acknowledge; without this wait the tail of the replay would die
    # with the process. Best-effort subscribers owe no acknowledgement.
    if not pub.wait_for_all_acked(ack if lossless else Duration(seconds=5)):
        print(f'error: not every message was acknowledged ({n} sent)', file=sys.stderr)
        return EXIT_FAILURE
    if not quiet:
        took = time.monotonic() - t_wall0
        print(f'replayed {n} messages from {bag.topic} on {topic} in {took:.2f} s '
              f'(rate {"lossless" if lossless else f"{rate:g}x"})')
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run ``replay``; return 0, 1 on a failed replay, 2 on bad arguments or input."""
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
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args_all)
    node = None
    try:
        node = rclpy.create_node('replay')
        return play(node, bag, args.rate, args.wait, args.quiet)
    except (KeyboardInterrupt, ExternalShutdownException):
        print('replay: interrupted', file=sys.stderr)
        return EXIT_SIGINT
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
