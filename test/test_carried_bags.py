"""The recordings in ``bags/``: each is byte for byte the output of its documented command."""

from __future__ import annotations

from pathlib import Path
import re
import shlex

from imu_planar_odom.cli.simulate import main as simulate_main
from imu_planar_odom.sim.experiments import EXPERIMENTS
import pytest

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / 'bags'


def readme_commands() -> list[list[str]]:
    """Return the ``simulate`` commands listed in bags/README.md, as argument lists."""
    text = (BAGS / 'README.md').read_text(encoding='utf-8')
    return [shlex.split(c)[1:] for c in re.findall(r'`(simulate [^`]+)`', text)
            if ' -o ' in c]


def test_readme_lists_exactly_the_demo_experiments() -> None:
    assert sorted(readme_commands()) == sorted(e.command() for e in EXPERIMENTS)


def test_bags_stay_small() -> None:
    total = sum(p.stat().st_size for p in BAGS.rglob('*') if p.is_file())
    assert total < 6 * 2**20


@pytest.mark.parametrize('experiment', EXPERIMENTS, ids=lambda e: e.key)
def test_carried_bag_is_the_fresh_simulation(experiment: object, tmp_path: Path) -> None:
    assert simulate_main(experiment.command(tmp_path)) == 0
    fresh, carried = experiment.bag(tmp_path), experiment.bag(BAGS)
    names = sorted(p.name for p in carried.iterdir())
    assert names == sorted(p.name for p in fresh.iterdir())
    for name in names:
        assert (fresh / name).read_bytes() == (carried / name).read_bytes(), name
    assert experiment.truth(tmp_path).read_bytes() == experiment.truth(BAGS).read_bytes()
