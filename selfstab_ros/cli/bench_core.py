"""``selfstab bench core``: the command line of :mod:`selfstab_ros.benchmarks.core_decision`."""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table and whether the targets are met; write CSV and PNG."""
    from selfstab_ros.benchmarks import core_decision as bench
    parser = argparse.ArgumentParser(prog='selfstab bench core', description=bench.__doc__)
    parser.add_argument('--sizes', type=int, nargs='+', default=[10**3, 10**4, 10**5, 10**6])
    parser.add_argument('--queries', type=int, default=300, help='decisions timed per cell')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', type=Path, default=Path('out/bench'))
    parser.add_argument('--quick', action='store_true', help='sizes 10^3..10^5, fewer queries')
    parser.add_argument('--overhead-only', action='store_true',
                        help='only the fixed per-decision cost (safe and recovering steps)')
    args = parser.parse_args(argv)
    if args.quick:
        args.sizes, args.queries = [10**3, 10**4, 10**5], 100
    result = bench.run(bench.Options(tuple(args.sizes), args.queries, args.seed,
                                     args.overhead_only),
                       echo=lambda line: print(line, flush=True))
    if args.overhead_only:
        return 0
    csv_path, png_path = bench.write_files(result.decisions, args.out)
    print(f'wrote {csv_path} and {png_path}')
    for line in bench.target_lines(result.decisions):
        print(line)
    return 0
