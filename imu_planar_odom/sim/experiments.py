"""
The simulated experiments the project carries in ``bags/``, and the command that makes each.

Every carried bag comes with its ground truth (``<bag>_truth.csv``) and is exactly the output
of :attr:`Experiment.command` (a test keeps the bytes identical, and ``bags/README.md`` lists
the commands). ``make demo`` runs them all.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from imu_planar_odom.sim.phone import Sampling


@dataclass(frozen=True)
class Experiment:
    """
    One carried recording.

    :param key: short name, also the bag's directory under ``bags/``.
    :param title: what it shows, for tables and figures.
    :param scenario: the ``simulate`` scenario.
    :param sampling: the options given to ``simulate`` (defaults otherwise).
    """

    key: str
    title: str
    scenario: str
    sampling: Sampling = field(default_factory=Sampling)

    def bag(self, root: Path) -> Path:
        """Return the bag directory under ``root`` (the ``bags/`` folder)."""
        return root / self.key

    def truth(self, root: Path) -> Path:
        """Return the ground-truth CSV under ``root``."""
        return root / f'{self.key}_truth.csv'

    def command(self, root: Path = Path('bags')) -> list[str]:
        """Return the ``simulate`` command line (without the program name) that makes it."""
        args = [self.scenario, '-o', str(self.bag(root)), '--truth', str(self.truth(root))]
        defaults = Sampling()
        if self.sampling.tilt_shift_g != defaults.tilt_shift_g:
            args += ['--tilt-shift-g', f'{self.sampling.tilt_shift_g:g}']
        if self.sampling.seed != defaults.seed:
            args += ['--seed', str(self.sampling.seed)]
        return args


#: The paper's accelerometer offset finding, forward (a_y), g: the offset that stopped the
#: velocity drift, "more than 30 %" away from the mean measured at rest.
PAPER_ZERO_DRIFT_OFFSET_G = 6.2e-3

EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment('lego_inner', 'LEGO inner track (7.08 m)', 'lego-inner'),
    Experiment('wheel', 'bicycle wheel, r = 22 cm, ten turns', 'wheel'),
    Experiment('demo_loop', 'rounded square, 1 m sides (6.40 m)', 'loop'),
    Experiment('lego_inner_tilted', 'LEGO inner track, tilted: +2 mg forward once moving',
               'lego-inner', Sampling(tilt_shift_g=0.002)),
    Experiment('stopgo', 'stop-and-go line, 5 m in five pushes', 'stopgo'),
)


def heading_drift_at_rest(seconds: float = 15.0, seed: int = 2026) -> tuple[float, float]:
    """
    Return the heading drift over ``seconds`` s at rest: (compensated, uncompensated), deg.

    A phone with the paper's gyro bias (5e-3 rad/s, the ``lego-inner`` phone) rests; the
    heading is integrated from the end of a 1 s rest window with the measured bias removed,
    and without it (the paper: "less than 5 degrees" predicted for 15 s).
    """
    from dataclasses import replace
    import math

    from imu_planar_odom.core.config import TrackerConfig
    from imu_planar_odom.core.offline import integrate_with_bias, track_arrays
    from imu_planar_odom.sim.motion import Motion
    from imu_planar_odom.sim.phone import read_motion
    from imu_planar_odom.sim.scenarios import merge_streams, SCENARIOS
    import numpy as np

    cfg = TrackerConfig(rest_duration=1.0, zupt=False)
    still = Motion('still', seconds, np.zeros_like, np.zeros_like, np.zeros_like)
    sampling = Sampling(rest_s=1.5, rest_after_s=0.0, seed=seed)
    rec = merge_streams(read_motion(still, SCENARIOS['lego-inner'].model, sampling), 'still')
    result = track_arrays(rec.stamp_ns, rec.accel, rec.gyro, cfg)
    bias = result.biases[0]
    start = int(np.searchsorted(rec.stamp_ns, bias.end_ns))
    t, a, g = rec.stamp_ns[start:], rec.accel[start:], rec.gyro[start:]
    end = int(np.searchsorted(t, t[0] + int(round(seconds * 1e9))))
    comp = integrate_with_bias(t, a, g, cfg, bias)
    raw = integrate_with_bias(t, a, g, cfg, replace(bias, w_z=0.0))
    return (math.degrees(comp.yaw[end] - comp.yaw[0]), math.degrees(raw.yaw[end] - raw.yaw[0]))
