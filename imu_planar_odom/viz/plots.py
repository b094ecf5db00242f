"""
PNG plots of planar trajectories: the path in odom, speed and heading over time.

matplotlib is imported on first use with the non-interactive Agg backend, so plotting works on
a headless robot or CI machine.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Track:
    """
    One curve to draw.

    :param label: legend text.
    :param stamp_ns: (N,) stamps, ns.
    :param x: (N,) m in odom; ``y`` likewise.
    :param yaw: (N,) heading, rad (``None`` to skip the heading plot).
    :param v: (N,) speed, m/s (``None`` to skip the speed plot).
    :param style: matplotlib line style.
    """

    label: str
    stamp_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray | None = None
    v: np.ndarray | None = None
    style: str = '-'


def _pyplot():
    """Return matplotlib.pyplot on the Agg backend."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_tracks(tracks: list[Track], out_dir: Path, title: str) -> list[Path]:
    """
    Draw ``trajectory.png`` (x-y in odom, equal axes) and ``speed_heading.png``.

    :returns: the files written.
    """
    plt = _pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = min(int(t.stamp_ns[0]) for t in tracks if len(t.stamp_ns))
    fig, ax = plt.subplots(figsize=(7, 6))
    for t in tracks:
        ax.plot(t.x, t.y, t.style, label=t.label, linewidth=1.4)
        if len(t.x):
            ax.plot(t.x[-1:], t.y[-1:], 'o', color=ax.lines[-1].get_color(), markersize=4)
    ax.plot([0.0], [0.0], 'k+', markersize=12, label='start (odom origin)')
    ax.set_xlabel('x in odom [m]')
    ax.set_ylabel('y in odom [m]')
    ax.set_title(title)
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.4)
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    files = [out_dir / 'trajectory.png']
    fig.savefig(files[0], dpi=110, bbox_inches='tight')
    plt.close(fig)

    fig, (ax_v, ax_h) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for t in tracks:
        secs = (t.stamp_ns - t0) * 1e-9
        if t.v is not None:
            ax_v.plot(secs, t.v, t.style, label=t.label, linewidth=1.2)
        if t.yaw is not None:
            ax_h.plot(secs, np.degrees(t.yaw), t.style, label=t.label, linewidth=1.2)
    ax_v.set_ylabel('speed along base_link x [m/s]')
    ax_h.set_ylabel('heading (yaw in odom) [deg]')
    ax_h.set_xlabel('time since first sample [s]')
    for a in (ax_v, ax_h):
        a.grid(True, alpha=0.4)
        a.legend(loc='best', fontsize=8)
    ax_v.set_title(title)
    fig.tight_layout()
    files.append(out_dir / 'speed_heading.png')
    fig.savefig(files[1], dpi=110, bbox_inches='tight')
    plt.close(fig)
    return files
