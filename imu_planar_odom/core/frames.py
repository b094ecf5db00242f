"""
The phone (IMU) frame and base_link, as named by ``forward_axis`` (REP-103).

Phone frame: x to the right edge, y to the top edge, z out of the screen; base_link: x forward
(the phone axis named by ``forward_axis``), y left, z up. The a_fwd, a_left and mount yaw
of each forward axis: docs/equations.md, *Frames*.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

FORWARD_AXES = ('+y', '-y', '+x', '-x')
ArrayOrFloat = np.ndarray | float


@dataclass(frozen=True)
class AxisMap:
    """
    Linear map from phone (a_x, a_y) to body (a_fwd, a_left).

    ``a_fwd = fx * a_x + fy * a_y`` and ``a_left = lx * a_x + ly * a_y`` (unitless coefficients
    of -1, 0 or 1). ``mount_yaw`` is the yaw of imu_link in base_link, rad.
    """

    fx: float
    fy: float
    lx: float
    ly: float
    mount_yaw: float

    def to_body(self, ax: ArrayOrFloat, ay: ArrayOrFloat) -> tuple[ArrayOrFloat, ArrayOrFloat]:
        """Return (a_fwd, a_left) in m/s² (base_link) from phone-frame (a_x, a_y) in m/s²."""
        return self.fx * ax + self.fy * ay, self.lx * ax + self.ly * ay


_MAPS = {
    '+y': AxisMap(fx=0.0, fy=1.0, lx=-1.0, ly=0.0, mount_yaw=-math.pi / 2),
    '-y': AxisMap(fx=0.0, fy=-1.0, lx=1.0, ly=0.0, mount_yaw=math.pi / 2),
    '+x': AxisMap(fx=1.0, fy=0.0, lx=0.0, ly=1.0, mount_yaw=0.0),
    '-x': AxisMap(fx=-1.0, fy=0.0, lx=0.0, ly=-1.0, mount_yaw=math.pi),
}


def axis_map(forward_axis: str) -> AxisMap:
    """
    Return the phone-to-body map for ``forward_axis``.

    :param forward_axis: one of ``+y`` (the paper's 1_y, default), ``-y``, ``+x``, ``-x``.
    :raises ValueError: for any other value.
    """
    try:
        return _MAPS[forward_axis]
    except KeyError:
        raise ValueError(f'forward_axis must be one of {", ".join(FORWARD_AXES)}, '
                         f'got {forward_axis!r}') from None
