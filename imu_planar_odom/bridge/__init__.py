"""The phone bridge: phone samples to sensor_msgs/Imu (issue 8, in progress)."""
