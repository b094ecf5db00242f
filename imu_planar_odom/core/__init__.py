"""
Pure numerics of planar IMU odometry (Umek and Kos): no rclpy, no message packages.

- :mod:`.frames`: the phone (IMU) frame to base_link mapping named by ``forward_axis``.
- :mod:`.config`: :class:`TrackerConfig`, validated once, shared by the node and offline tools.
- :mod:`.bias`: rest-window bias estimation, sample by sample.
- :mod:`.algorithms`: Algorithm 1 (accelerometer + gyro), Algorithm 2 (accelerometer only)
  and Algorithm 3 (planar strapdown), each one per-sample ``step``.
- :mod:`.covariance`: the error-state covariance, one recursion per integrated sample.
- :mod:`.stationary`: stop detection and zero-velocity updates.
- :mod:`.tracker`: the per-sample pipeline the node runs (validate, calibrate, integrate).
- :mod:`.offline`: that same pipeline looped over whole recordings, and the zero-drift refit.
"""
