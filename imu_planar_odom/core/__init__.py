"""
Pure numerics of planar IMU odometry (Umek and Kos): no rclpy, no message packages.

- :mod:`.frames`: the phone (IMU) frame to base_link mapping named by ``forward_axis``.
- :mod:`.config`: :class:`TrackerConfig`, validated once, shared by the node and offline tools.
- :mod:`.errors`: the core's errors (a bad setting, a face-down phone).
- :mod:`.bias`: rest-window bias estimation, sample by sample.
- :mod:`.noise`: the long-run noise level of a still window, which governs sums of samples.
- :mod:`.algorithms`: Algorithm 1 (accelerometer + gyro), Algorithm 2 (accelerometer only)
  and Algorithm 3 (planar strapdown), each one per-sample ``step``.
- :mod:`.covariance`: the error-state covariance, one recursion per integrated sample.
- :mod:`.stationary`: stop detection and zero-velocity updates.
- :mod:`.updates`: what one step of the pipeline returns, and its counts.
- :mod:`.tracker`: the per-sample pipeline the node runs (validate, calibrate, integrate).
- :mod:`.offline`: that same pipeline over whole recordings; integration with given
  biases; tracking with zero-drift offsets.
- :mod:`.zero_drift`: drift-free offsets fitted offline per moving segment.
- :mod:`.scoring`: a track scored against a ground truth.
- :mod:`.health`: input rate, jitter and silence, mapped to a diagnostic level.
"""
