"""The benchmarks' interleaved best-of timing (``benchmarks/timing.py``): order and result."""

from __future__ import annotations

from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

from timing import best_interleaved  # noqa: E402


def test_rounds_rotate_the_order_and_keep_each_best(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = iter(range(1000))
    monkeypatch.setattr('timing.time.perf_counter', lambda: float(next(clock)))
    calls: list[str] = []
    cost = {'a': [5, 1, 3], 'b': [2, 4, 6], 'c': [7, 7, 0]}

    def contender(name: str) -> object:
        def call() -> None:
            calls.append(name)
            for _ in range(cost[name][sum(c == name for c in calls) - 1] - 1):
                next(clock)  # each tick spent inside the call is one second of its time
        return call

    best = best_interleaved({k: contender(k) for k in 'abc'}, runs=3)
    assert calls == ['a', 'b', 'c', 'b', 'c', 'a', 'c', 'a', 'b']
    assert best == {'a': 1.0, 'b': 2.0, 'c': 1.0}  # c's 0 ticks still take one clock step


def test_runs_must_be_positive() -> None:
    with pytest.raises(ValueError, match='runs must be >= 1, got 0'):
        best_interleaved({'a': lambda: None}, 0)
