"""
Input and output over arrays: phone-app CSV readers and rosbag2 MCAP bag I/O.

Nothing here imports rclpy: bags are written and read with rosbags, so the offline tools run
without a ROS install.
"""
