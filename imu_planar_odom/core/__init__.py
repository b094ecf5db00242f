"""
Pure numerics of planar IMU odometry (Umek and Kos): no rclpy, no message packages.

- :mod:`.frames`: the phone (IMU) frame to base_link mapping named by ``forward_axis``.
- :mod:`.config`: :class:`TrackerConfig`, validated once, shared by the node and offline tools.
- :mod:`.bias`: rest-window bias estimation, streaming and batch.
- :mod:`.algorithms`: Algorithm 1 (accelerometer + gyro) and Algorithm 2 (accelerometer only),
  each as a per-sample ``step`` and a batch function over arrays.
- :mod:`.tracker`: the streaming pipeline the node runs (validate, calibrate, integrate).
- :mod:`.offline`: the same pipeline over whole arrays, vectorised where the recursion allows.
"""
