"""
The nodes' parameters, without rclpy: tables, YAML, ``--help`` and the check of overrides.

- :mod:`.tracker`: the ``tracker`` node's table (the core's :class:`TrackerConfig` fields
  and the node's own), rendered as ``config/tracker.yaml`` and ``tracker --help``; ``track``
  reads its ranges too.
- :mod:`.bridge`: the ``phone_bridge`` node's table (``config/phone_bridge.yaml``).
- :mod:`.guard`: refuses overrides a node does not declare (rclpy keeps them silently).
"""
