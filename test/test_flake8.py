# Copyright 2026 imu_planar_odom maintainers. Apache-2.0.
"""ament_flake8 over the package, the tests and the benchmarks (line length 99)."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8() -> None:
    paths = [str(ROOT / p) for p in ('imu_planar_odom', 'test', 'benchmarks', 'setup.py')]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
