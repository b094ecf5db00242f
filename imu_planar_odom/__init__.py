"""Planar odometry from a smartphone IMU, after Umek and Kos (iPhone 4 sensors)."""

__version__ = '0.1.0'
