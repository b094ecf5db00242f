"""
Planar odometry from a smartphone IMU, after Umek and Kos (iPhone 4 sensors).

- :mod:`.core`: the numerics (bias estimation, Algorithms 1, 2 and 3, zero-velocity updates,
  the covariance), without ROS;
- :mod:`.io`: phone-app CSV exports and rosbag2 MCAP bags, without rclpy;
- :mod:`.bridge`: a phone on the network (Sensor Logger's push, phyphox's remote access) to
  Imu samples on the ROS clock, without ROS;
- :mod:`.params`: the nodes' parameter tables;
- :mod:`.ros`: the ``tracker`` and ``phone_bridge`` nodes;
- :mod:`.sim`: synthetic recordings with exact ground truth;
- :mod:`.viz`: the figures and the accuracy table;
- :mod:`.cli`: the executables.
"""

__version__ = '0.1.0'
