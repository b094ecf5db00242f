# noqa: A005  (imu_planar_odom.io is always imported by its full name)
"""
Input and output over arrays: phone-app CSV readers and rosbag2 MCAP bag I/O.

Nothing here imports rclpy: bags are written and read with rosbags, so the offline tools run
without a ROS install.
"""
