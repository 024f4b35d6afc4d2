"""``selfstab bench supervisor``: the command line of the supervisor latency benchmark.

The work is in :mod:`selfstab_ros.benchmarks.supervisor_latency`.
"""
from __future__ import annotations

import sys
from collections.abc import Sequence

from selfstab_ros.commandline import Parser, positive

PROG = 'selfstab bench supervisor'


def parser() -> Parser:
    """The options of ``selfstab bench supervisor``."""
    from selfstab_ros.benchmarks import supervisor_latency as bench
    p = Parser(PROG, bench.__doc__)
    p.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0], metavar='HZ',
                   help='state rates')
    p.add_argument('--seconds', type=float, default=2.0,
                   help='measured seconds per run (at least 300 states)')
    p.add_argument('--rounds', type=positive, default=2,
                   help='runs per node, alternating relay and supervisor')
    p.add_argument('--placements', nargs='+', default=list(bench.PLACEMENTS),
                   choices=list(bench.PLACEMENTS), metavar='PLACEMENT',
                   help='same: one executor in this process; cross: the node in a child '
                   'process; parallel: relay and supervisors in child processes at once')
    p.add_argument('--scenarios', nargs='+', default=['safe', 'recovering'],
                   choices=sorted(bench.SCENARIOS), metavar='SCENARIO',
                   help=f'of {", ".join(sorted(bench.SCENARIOS))}')
    p.add_argument('--executors', nargs='+', default=list(bench.EXECUTORS),
                   choices=list(bench.EXECUTORS), metavar='EXECUTOR',
                   help='executor of every node in a pass (relay, supervisor, probe)')
    p.add_argument('--json', action='store_true',
                   help='print the results as JSON on stdout (the tables go to stderr)')
    p.add_argument('--no-handler', dest='handler', action='store_false',
                   help='skip the callback-cost table')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the table (or, with ``--json``, the results as JSON)."""
    from selfstab_ros.benchmarks import supervisor_latency as bench
    args = parser().parse_args(argv)
    options = bench.Options(tuple(args.rates), args.seconds, args.rounds,
                            tuple(args.placements), tuple(args.scenarios),
                            tuple(args.executors), args.handler)
    text = sys.stderr if args.json else sys.stdout
    report = bench.run(options, echo=lambda line: print(line, file=text, flush=True))
    print(report.to_text(), file=text)
    if args.json:
        print(report.to_json())
    return 0
