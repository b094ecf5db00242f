"""
The phone bridge without ROS: phone samples from the network to Imu samples on the ROS clock.

Which module does what, and the ``phone_bridge`` node that runs them: docs/phone_bridge.md,
*Code*.
"""
