"""
Shared fixtures: keep DDS traffic on this machine and in a domain of its own.

Every test run picks a ROS domain from its process id, so parallel runs on a shared machine
(CI beside a developer) do not hear each other; discovery stays on localhost.
"""

from __future__ import annotations

import os
from typing import Iterator

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')


@pytest.fixture
def ros_context() -> Iterator[object]:
    """Yield a private, initialised rclpy Context; shut it down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
