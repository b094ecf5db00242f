"""
Pure numerics of planar IMU odometry (Umek and Kos): no rclpy, no message packages.

The per-sample pipeline is :mod:`.tracker` (whole recordings: :mod:`.offline`); each module's
docstring says what it holds, and docs/equations.md and docs/drift_control.md the reference.
"""
