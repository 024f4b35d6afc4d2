"""benchmarks of selfstab_ros."""
from __future__ import annotations

import timeit

__all__ = ['reference_loop_us']


def reference_loop_us(repeats: int = 5, number: int = 2000) -> float:
    """Return the host's speed as one figure: microseconds of a fixed pure-Python loop.

    ``sum(range(1000))``, the fastest of ``repeats`` batches of ``number`` calls. Benchmarks
    print it beside their figures so runs on other days, on a shared machine whose speed
    changes, can be compared: a host half as fast doubles both it and the figures.
    """
    best = min(timeit.repeat('sum(range(1000))', number=number, repeat=repeats))
    return best / number * 1e6
