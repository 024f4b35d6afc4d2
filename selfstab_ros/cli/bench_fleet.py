"""``selfstab bench fleet``: the command line of :mod:`selfstab_ros.benchmarks.fleet`."""
from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark (or, with ``--from-csv``, print and draw an earlier run's points)."""
    from selfstab_ros.benchmarks import fleet as bench
    parser = argparse.ArgumentParser(prog='selfstab bench fleet', description=bench.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--robots', type=int, nargs='+', default=[1, 10, 50, 100, 200],
                        help='fleet sizes N')
    parser.add_argument('--modes', nargs='+', default=list(bench.DEFAULT_MODES),
                        choices=bench.MODES)
    parser.add_argument('--rate', type=float, default=50.0, help='states per second per robot')
    parser.add_argument('--seconds', type=float, default=10.0, help='measured seconds per point')
    parser.add_argument('--max-processes', type=int, default=10,
                        help='largest N run as one process per robot (each costs a Python '
                        'interpreter and an executor)')
    parser.add_argument('--fleet-processes', type=int, default=os.cpu_count() or 1,
                        help='fleet processes of the fleets mode (default: one per core)')
    parser.add_argument('--robots-per-shard', type=int, default=25,
                        help='robots per load-generator process')
    parser.add_argument('--executor', default='events', choices=('events', 'single_threaded'),
                        help='executor of the processes under test')
    parser.add_argument('--base-tree', default='',
                        help='source tree of the fleet_base mode (e.g. git archive of an '
                        'earlier commit): the fleet measured from there in the same run')
    parser.add_argument('--profile', default='', metavar='DIR',
                        help='sample each fleet process with py-spy (pip install py-spy) '
                        'during its window into DIR/<mode>_<N>.txt and print the top items')
    parser.add_argument('--csv', type=Path, help='write the points here')
    parser.add_argument('--png', type=Path, help='draw the cost curve here')
    parser.add_argument('--quick', action='store_true',
                        help='a smoke run: N = 1, 10, 100, 3 s per point (about 2 minutes)')
    parser.add_argument('--from-csv', type=Path,
                        help='measure nothing: print and draw the points of this CSV')
    args = parser.parse_args(argv)
    if args.quick:
        args.robots, args.seconds = [1, 10, 100], 3.0
    if args.from_csv:
        points = bench.read_csv(args.from_csv)
        print(bench.table(points))
        if args.png:
            bench.plot(points, args.png)
        return 0
    options = bench.Options(tuple(args.robots), tuple(args.modes), args.rate, args.seconds,
                            args.max_processes, args.fleet_processes, args.robots_per_shard,
                            args.executor, args.base_tree, args.profile)
    report = bench.run(options, echo=lambda line: print(line, flush=True))
    print(report.to_text())
    if args.csv:
        bench.write_csv(report.points, args.csv)
    if args.png and report.points:
        bench.plot(report.points, args.png)
    return 0
