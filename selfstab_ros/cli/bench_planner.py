"""``selfstab bench planner``: the command line of :mod:`selfstab_ros.benchmarks.planner`."""
from __future__ import annotations

from collections.abc import Sequence

from selfstab_ros.commandline import Parser, positive

PROG = 'selfstab bench planner'


def parser() -> Parser:
    """The options of ``selfstab bench planner``."""
    from selfstab_ros.benchmarks import planner as bench
    p = Parser(PROG, bench.__doc__, paragraphs=1)
    p.add_argument('--transitions', type=positive, default=1_000_000,
                   help='recorded transitions in the store')
    p.add_argument('--queries', type=positive, default=1000, help='decisions timed')
    p.add_argument('--horizon', type=positive, default=5, help="the planner's horizon")
    p.add_argument('--seed', type=int, default=0, help='seed of the store and the queries')
    p.add_argument('--quick', action='store_true', help='10^4 transitions, 100 queries')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Print the decision-time table; return the exit code."""
    from selfstab_ros.benchmarks import planner as bench
    args = parser().parse_args(argv)
    n = 10_000 if args.quick else args.transitions
    queries = 100 if args.quick else args.queries
    rows = bench.run(n, queries, args.horizon, args.seed)
    rows += bench.lander_rows(queries, args.seed)
    print('\n'.join(bench.table_lines(rows, n, queries)))
    return 0
