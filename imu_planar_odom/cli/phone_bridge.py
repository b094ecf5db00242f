"""
``phone_bridge``: a phone on the network to ``sensor_msgs/Imu``.

Run as ``ros2 run imu_planar_odom phone_bridge``.
``main`` is :func:`imu_planar_odom.cli.node_main.run_node`, as for ``tracker``.
"""

from __future__ import annotations

import sys

from imu_planar_odom.cli.node_main import run_node
from imu_planar_odom.params.bridge import bridge_help_table

DESCRIPTION = """\
Live IMU from a phone: Sensor Logger's HTTP Push (this node is the HTTP server the app posts
to) or phyphox's remote access (this node polls the app), published as sensor_msgs/Imu on the
phone's own clock, accelerometer and gyroscope merged as csv2bag merges them.

Publishes   imu   sensor_msgs/Imu   phone frame (frame_id): x right edge, y top edge, z out of
                                    the screen; m/s^2 with gravity (+9.81 on z face-up), rad/s;
                                    stamps: the phone's, shifted onto the ROS clock by a robust
                                    offset that only slews once settled (stamps:=phone_raw: the
                                    phone's UTC stamps untouched)

Sensor Logger: Settings > Data Streaming > HTTP Push, URL http://THIS_HOST:8000/push?token=...
  (enable Accelerometer, Gravity or Total Acceleration, Gyroscope; turn camera streaming off).
phyphox: load config/imu_planar_odom.phyphox, menu > Allow remote access, then
  -p source:=phyphox -p phyphox_url:=http://PHONE:8080

The first 2 s of a session are held until the clock offset has settled; afterwards a sample
waits only for the next accelerometer sample (about one accelerometer period).
"""

EPILOG = """\
parameters (set with --ros-args -p NAME:=VALUE, or --params-file config/phone_bridge.yaml):
{table}

examples:
  ros2 run imu_planar_odom phone_bridge --ros-args -p bind_address:=0.0.0.0 \\
      -p token_file:=$HOME/.config/imu_planar_odom/token
  ros2 run imu_planar_odom phone_bridge --ros-args -p source:=phyphox \\
      -p phyphox_url:=http://192.168.1.20:8080

exit codes: 0 after Ctrl-C or a shutdown; 2 on bad parameters, a port in use, a missing token
for a non-loopback address, unreadable token or TLS files (one error: line).
"""


def main(argv: list[str] | None = None) -> int:
    """Run the node until Ctrl-C; return 0, or 2 with one ``error:`` line on bad parameters."""
    def make_node(sources: object) -> object:
        from imu_planar_odom.ros.bridge_node import PhoneBridgeNode
        return PhoneBridgeNode(param_sources=sources)

    return run_node(argv, 'phone_bridge', DESCRIPTION,
                    EPILOG.format(table=bridge_help_table()), make_node)


if __name__ == '__main__':
    sys.exit(main())
