"""The benchmarks' interleaved best-of timing (``benchmarks/timing.py``): order and result."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

from timing import best_interleaved  # noqa: E402


def test_rounds_rotate_the_order_and_keep_each_best(monkeypatch: pytest.MonkeyPatch) -> None:
    now = [0.0]  # a fake clock, s: only the calls advance it, each by its cost
    monkeypatch.setattr('timing.time.perf_counter', lambda: now[0])
    calls: list[str] = []
    cost = {'a': [5.0, 1.0, 3.0], 'b': [2.0, 4.0, 6.0], 'c': [7.0, 7.0, 0.5]}

    def contender(name: str) -> Callable[[], None]:
        def call() -> None:
            calls.append(name)
            now[0] += cost[name].pop(0)
        return call

    best = best_interleaved({k: contender(k) for k in 'abc'}, runs=3)
    assert calls == ['a', 'b', 'c', 'b', 'c', 'a', 'c', 'a', 'b']
    assert best == {'a': 1.0, 'b': 2.0, 'c': 0.5}


def test_runs_must_be_positive() -> None:
    with pytest.raises(ValueError, match='runs must be >= 1, got 0'):
        best_interleaved({'a': lambda: None}, 0)
