"""
Best-of timing for ratios measured side by side.

A shared machine's speed drifts over seconds to minutes. Timing one
contender's runs as a block and then the other's lets such a drift between the blocks move
the ratio; :func:`best_interleaved` runs the contenders in rounds, each once per round, so a
drift reaches all of them alike.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import time


def best_interleaved(contenders: Mapping[str, Callable[[], object]],
                     runs: int) -> dict[str, float]:
    """
    Return the best wall time of each contender over ``runs`` rounds, s.

    Each round calls every contender once, the order rotated by one each round, so none is
    always first (after a pause) or last.

    :param contenders: name -> a call to time (its result is ignored).
    :param runs: rounds, >= 1.
    """
    if runs < 1:
        raise ValueError(f'runs must be >= 1, got {runs}')
    names = list(contenders)
    best = {name: float('inf') for name in names}
    for k in range(runs):
        for name in names[k % len(names):] + names[:k % len(names)]:
            start = time.perf_counter()
            contenders[name]()
            best[name] = min(best[name], time.perf_counter() - start)
    return best
