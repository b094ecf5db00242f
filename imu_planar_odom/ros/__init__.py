"""
Thin ROS 2 glue around the core and the bridge.

- :mod:`.node`: the ``tracker`` node; :mod:`.declare` declares its parameters.
- :mod:`.bridge_node`: the ``phone_bridge`` node.
- :mod:`.conversions`, :mod:`.odometry_layout`: messages to and from the core's numbers, the
  Odometry covariance layout (the Path kept serialised is
  :mod:`imu_planar_odom.io.path_buffer`, shared with the bag writer).
- :mod:`.diagnostics`: the ``/diagnostics`` status of both nodes.
- :mod:`.loopback`: the ``tracker`` node run in-process on a recording (``demo``, tests).
- :mod:`.errors`: a node that cannot start.
"""
