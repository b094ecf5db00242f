"""Thin ROS 2 glue: the ``tracker`` node, message conversions and its parameters."""
