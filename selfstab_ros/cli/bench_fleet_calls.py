"""``selfstab bench fleet-calls``: command line of :mod:`selfstab_ros.benchmarks.fleet_calls`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Measure the per-state Python of N supervisors in one process; print the table."""
    from selfstab_ros.benchmarks import fleet_calls as bench
    parser = argparse.ArgumentParser(prog='selfstab bench fleet-calls', description=bench.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--robots', type=int, default=100, help='supervisors in the process')
    parser.add_argument('--rounds', type=int, default=40, help='passes over all robots per run')
    parser.add_argument('--repeats', type=int, default=2,
                        help='child processes per tree (alternating with the base tree)')
    parser.add_argument('--base-tree', default='',
                        help='another source tree (e.g. git worktree add DIR <commit>) to '
                        'measure in the same run')
    args = parser.parse_args(argv)
    if args.robots < 1 or args.rounds < 1 or args.repeats < 1:
        parser.error('--robots, --rounds and --repeats must be at least 1')
    try:
        lines = bench.compare(args.robots, args.rounds, args.repeats, args.base_tree,
                              say=lambda line: print(line, flush=True))
    except (FileNotFoundError, RuntimeError) as exc:
        print(f'selfstab bench fleet-calls: {exc}', file=sys.stderr)
        return 1
    print('\n'.join(lines))
    return 0
