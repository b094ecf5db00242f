"""Errors raised by :mod:`imu_planar_odom.ros`."""


class RosError(Exception):
    """Base class of the ROS glue's errors."""


class StartupError(RosError):
    """The node cannot start (bad parameter, missing tf2_ros); the message is one line."""
