"""
Shared fixtures: keep DDS traffic on this machine and in a domain of its own.

Every test run picks a ROS domain from its process id, so parallel runs on a shared machine
(CI beside a developer) do not hear each other; discovery stays on localhost.

Tests marked ``full`` (the rest of a matrix whose sample CI runs) are deselected unless
``$IMU_PLANAR_ODOM_FULL_TESTS`` is set, as ``benchmarks/full_tests.py`` sets it; the same
variable gives the fuzz tests their full number of examples (:data:`FULL`).
"""

from __future__ import annotations

import os
import signal
from typing import Iterator

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')

#: Run the full sets: every combination, every example, whole recordings.
FULL = bool(os.environ.get('IMU_PLANAR_ODOM_FULL_TESTS'))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Deselect the tests marked ``full`` unless the full sets were asked for."""
    if FULL:
        return
    full = [item for item in items if item.get_closest_marker('full') is not None]
    if full:
        config.hook.pytest_deselected(items=full)
        items[:] = [item for item in items if item.get_closest_marker('full') is None]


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


@pytest.fixture
def sigint_not_ignored() -> Iterator[None]:
    """
    Let SIGINT interrupt, and children start with it, even if this process ignores it.

    A shell starts a background job with SIGINT ignored (pytest run as ``make test &`` from a
    script); the tools keep an ignored signal ignored, as such a job expects.
    """
    old = signal.getsignal(signal.SIGINT)
    if old is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
