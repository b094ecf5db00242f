"""Algorithms 1 and 2: the worked example's signs, reversing, and the axis map."""

from __future__ import annotations

import math

from imu_planar_odom.core.algorithms import Algorithm1, Algorithm2, PlanarState
from imu_planar_odom.core.frames import axis_map
import pytest


def test_worked_example_phone_reads_negative_ax_when_turning_left() -> None:
    # Forward at 1 m/s, turning left at +0.5 rad/s: centripetal a_left = v·w = +0.5 m/s²,
    # which a phone with +y forward reads as a_x = -0.5 m/s².
    a_fwd, a_left = axis_map('+y').to_body(-0.5, 0.0)
    assert (a_fwd, a_left) == (0.0, 0.5)
    one = Algorithm1(PlanarState(v=1.0))
    two = Algorithm2(PlanarState(v=1.0), min_speed=0.01)
    for _ in range(100):
        s1 = one.step(0.01, a_fwd, a_left, 0.5)
        s2 = two.step(0.01, a_fwd, a_left, 0.5)
    for s in (s1, s2):
        assert s.y > 0.2 and 0.0 < s.x < 1.0  # drifted toward odom +y
        assert s.yaw == pytest.approx(0.5, abs=0.02)  # turned counter-clockwise
        assert s.v == pytest.approx(1.0, abs=0.02)
    # Both follow the circle of radius v/w = 2 m centred at (0, 2).
    for s in (s1, s2):
        assert math.hypot(s.x, s.y - 2.0) == pytest.approx(2.0, abs=0.02)


@pytest.mark.parametrize('axis, phone, body', [
    ('+y', (1.0, 2.0), (2.0, -1.0)),
    ('-y', (1.0, 2.0), (-2.0, 1.0)),
    ('+x', (1.0, 2.0), (1.0, 2.0)),
    ('-x', (1.0, 2.0), (-1.0, -2.0)),
])
def test_axis_map(axis: str, phone: tuple[float, float], body: tuple[float, float]) -> None:
    m = axis_map(axis)
    assert m.to_body(*phone) == body
    # The map is a rotation by -mount_yaw: phone vector rotated into base_link.
    c, s = math.cos(m.mount_yaw), math.sin(m.mount_yaw)
    rotated = (c * phone[0] - s * phone[1], s * phone[0] + c * phone[1])
    assert rotated == pytest.approx(body, abs=1e-12)


def test_axis_map_rejects_unknown_axis() -> None:
    with pytest.raises(ValueError, match='forward_axis'):
        axis_map('z')


def test_algorithm2_cannot_reverse() -> None:
    # 1 s at +1 m/s², then 2 s at -1 m/s²: the body stops at x = 1 m and backs to x = 0.5 m.
    one = Algorithm1(PlanarState())
    two = Algorithm2(PlanarState(), min_speed=0.01)
    for a in [1.0] * 100 + [-1.0] * 200:
        s1 = one.step(0.01, a, 0.0, 0.0)
        s2 = two.step(0.01, a, 0.0, 0.0)
    assert s1.x == pytest.approx(0.5, abs=0.02) and s1.v == pytest.approx(-1.0, abs=1e-9)
    # Algorithm 2's speed is |V|: it stalls at the turning point instead of backing up.
    assert s2.x == pytest.approx(1.0, abs=0.02) and abs(s2.v) < 0.05
