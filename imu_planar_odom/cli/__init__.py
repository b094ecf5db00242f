"""
Command-line entry points: one module per executable.

Beside them, what they share: argument helpers (``arguments``), progress lines (``progress``)
and the ROS node process wrapper (``node_main``).
"""
