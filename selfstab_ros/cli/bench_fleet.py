"""``selfstab bench fleet``: the command line of :mod:`selfstab_ros.benchmarks.fleet`."""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab bench fleet'


def parser() -> Parser:
    """The options of ``selfstab bench fleet``."""
    from selfstab_ros.benchmarks import fleet as bench
    p = Parser(PROG, bench.__doc__)
    p.add_argument('--robots', type=positive, nargs='+', default=[1, 10, 50, 100, 200],
                   metavar='N', help='fleet sizes N')
    p.add_argument('--modes', nargs='+', default=list(bench.DEFAULT_MODES), choices=bench.MODES,
                   metavar='MODE', help=f'what to measure, of {", ".join(bench.MODES)}')
    p.add_argument('--rate', type=float, default=50.0, help='states per second per robot')
    p.add_argument('--seconds', type=float, default=10.0, help='measured seconds per point')
    p.add_argument('--max-processes', type=int, default=10,
                   help='largest N run as one process per robot (each costs a Python '
                   'interpreter and an executor)')
    p.add_argument('--fleet-processes', type=positive,
                   help='fleet processes of the fleets mode (default: one per core)')
    p.add_argument('--robots-per-shard', type=positive, default=25,
                   help='robots per load-generator process')
    p.add_argument('--executor', default='events', choices=('events', 'single_threaded'),
                   help='executor of the processes under test')
    p.add_argument('--profile', default='', metavar='DIR',
                   help='sample each fleet process with py-spy (pip install py-spy) during its '
                   'window into DIR/<mode>_<N>.txt and print the top items (default: no '
                   'profile)')
    p.add_argument('--csv', type=Path, help='write the points here (default: no CSV)')
    p.add_argument('--png', type=Path, help='draw the cost curve here (default: no figure)')
    p.add_argument('--quick', action='store_true',
                   help='a smoke run: N = 1, 10, 100, 3 s per point (about 2 minutes)')
    p.add_argument('--from-csv', type=Path, metavar='CSV',
                   help='measure nothing: print and draw the points of this CSV (default: '
                   'measure)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark (or, with ``--from-csv``, print and draw an earlier run's points)."""
    from selfstab_ros.benchmarks import fleet as bench
    args = parser().parse_args(argv)
    if args.quick:
        args.robots, args.seconds = [1, 10, 100], 3.0
    if args.from_csv and not args.from_csv.is_file():
        return fail(PROG, f'{args.from_csv}: no such file')
    try:
        if args.from_csv:
            points = bench.read_csv(args.from_csv)
            print(bench.table(points))
            if args.png:
                bench.plot(points, args.png)
            return 0
    except (OSError, ValueError, TypeError) as exc:
        return fail(PROG, f'{args.from_csv}: not a bench fleet CSV: {exc}')
    options = bench.Options(tuple(args.robots), tuple(args.modes), args.rate, args.seconds,
                            args.max_processes, args.fleet_processes or os.cpu_count() or 1,
                            args.robots_per_shard,
                            args.executor, args.profile)
    report = bench.run(options, echo=lambda line: print(line, flush=True))
    print(report.to_text())
    try:
        if args.csv:
            bench.write_csv(report.points, args.csv)
        if args.png and report.points:
            bench.plot(report.points, args.png)
    except OSError as exc:
        return fail(PROG, f'cannot write the results: {exc}')
    return 0
