"""``selfstab bench planner``: the command line of :mod:`selfstab_ros.benchmarks.planner`."""
from __future__ import annotations

import argparse
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Print the decision-time table; return the exit code."""
    from selfstab_ros.benchmarks import planner as bench
    parser = argparse.ArgumentParser(prog='selfstab bench planner',
                                     description=(bench.__doc__ or '').split('\n\n')[0])
    parser.add_argument('--transitions', type=int, default=1_000_000)
    parser.add_argument('--queries', type=int, default=1000)
    parser.add_argument('--horizon', type=int, default=5)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--quick', action='store_true', help='10^4 transitions, 100 queries')
    args = parser.parse_args(list(argv) if argv is not None else None)
    n = 10_000 if args.quick else args.transitions
    queries = 100 if args.quick else args.queries
    rows = bench.run(n, queries, args.horizon, args.seed)
    print('\n'.join(bench.table_lines(rows, n, queries)))
    return 0
