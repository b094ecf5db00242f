"""
``tracker``: the planar IMU odometry node (``ros2 run imu_planar_odom tracker``).

``main`` is :func:`imu_planar_odom.cli.node_main.run_node`: the Jazzy examples' ``main``.
"""

from __future__ import annotations

import sys

from imu_planar_odom.cli.node_main import run_node
from imu_planar_odom.params.tracker import help_table

DESCRIPTION = """\
Planar odometry from a smartphone IMU lying face-up (Umek & Kos, Algorithms 1 and 2, and the
planar strapdown Algorithm 3), with zero-velocity updates at every stop (zupt).

Subscribes  imu           sensor_msgs/Imu    phone frame: x right edge, y top edge, z out of
                                             the screen; m/s^2 (+9.81 on z face-up), rad/s
Publishes   odom          nav_msgs/Odometry  per sample after calibration, odom -> base_link,
                                             with the propagated covariance
            path          nav_msgs/Path      every path_period s
            ~/stationary  std_msgs/Bool      true while a stop holds the pose (latched)
Service     ~/reset       std_srvs/Trigger   calibrate again, pose back to the origin

Keep the phone still for rest_duration s at start: the biases are averaged there (or start
from a bias file: bias_file, use_bias_file). They are refined at every stop.
"""

EPILOG = """\
parameters (set with --ros-args -p NAME:=VALUE, or --params-file config/tracker.yaml):
{table}

example:
  ros2 run imu_planar_odom tracker --ros-args -r imu:=/phone/imu -p algorithm:=1
"""


def main(argv: list[str] | None = None) -> int:
    """Run the node until Ctrl-C; return 0, or 2 with one ``error:`` line on bad parameters."""
    def make_node(sources: object) -> object:
        from imu_planar_odom.ros.node import TrackerNode
        return TrackerNode(param_sources=sources)

    return run_node(argv, 'tracker', DESCRIPTION, EPILOG.format(table=help_table()), make_node)


if __name__ == '__main__':
    sys.exit(main())
