"""Thin ROS 2 glue: the nodes, message conversions and the Odometry covariance layout."""
