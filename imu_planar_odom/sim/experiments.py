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
    :param paper: what the paper reports for it, for the accuracy table.
    """

    key: str
    title: str
    scenario: str
    sampling: Sampling = field(default_factory=Sampling)
    paper: str = ''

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
    Experiment('lego_inner', 'LEGO inner track (7.08 m)', 'lego-inner',
               paper='figs. 5-8: Algorithm 1 "much more faithful" than Algorithm 2'),
    Experiment('wheel', 'bicycle wheel, r = 22 cm, ten turns', 'wheel',
               paper='fig. 9: "circles with the radius of about r = 22 cm"'),
    Experiment('demo_loop', 'rounded square, 1 m sides (6.40 m)', 'loop'),
    Experiment('lego_inner_tilted', 'LEGO inner track, tilted: +2 mg forward once moving',
               'lego-inner', Sampling(tilt_shift_g=0.002),
               paper='zero-drift offset 6.2e-3 g, >30 % from the rest mean'),
)
