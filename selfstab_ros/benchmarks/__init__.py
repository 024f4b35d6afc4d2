"""The benchmarks of selfstab_ros (``selfstab bench ...``) and the host speed they report."""
from __future__ import annotations

import timeit

__all__ = ['reference_loop_us']


def reference_loop_us(repeats: int = 5, number: int = 2000) -> float:
    """Return the host's speed as one figure: microseconds of a fixed pure-Python loop.

    ``sum(range(1000))``, the fastest of ``repeats`` batches of ``number`` calls. Benchmarks
    print it beside their figures, so a run on a slow core shows as one. It shows only the
    core's speed for plain Python. A host slowed by memory, caches or the hypervisor's
    scheduling can keep it unchanged: it once read 30.6 us, as usual, on a morning when a raw
    relay cost about 1.7x its usual figure.
    """
    best = min(timeit.repeat('sum(range(1000))', number=number, repeat=repeats))
    return best / number * 1e6
