"""``selfstab bench core``: the command line of :mod:`selfstab_ros.benchmarks.core_decision`."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab bench core'


def parser() -> Parser:
    """The options of ``selfstab bench core``."""
    from selfstab_ros.benchmarks import core_decision as bench
    p = Parser(PROG, bench.__doc__)
    p.add_argument('--sizes', type=positive, nargs='+', default=[10**3, 10**4, 10**5, 10**6],
                   metavar='N', help='the |Psi| sizes timed')
    p.add_argument('--queries', type=positive, default=300, help='decisions timed per cell')
    p.add_argument('--seed', type=int, default=0, help='seed of the models and the queries')
    p.add_argument('--out', type=Path, default=Path('out/bench'),
                   help='folder of core_decision.csv and core_decision.png')
    p.add_argument('--quick', action='store_true', help='sizes 10^3..10^5, 100 queries')
    p.add_argument('--overhead-only', action='store_true',
                   help='only the fixed per-decision cost (safe and recovering steps)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table and whether the targets are met; write CSV and PNG."""
    from selfstab_ros.benchmarks import core_decision as bench
    args = parser().parse_args(argv)
    if args.quick:
        args.sizes, args.queries = [10**3, 10**4, 10**5], 100
    result = bench.run(bench.Options(tuple(args.sizes), args.queries, args.seed,
                                     args.overhead_only),
                       echo=lambda line: print(line, flush=True))
    if args.overhead_only:
        return 0
    try:
        csv_path, png_path = bench.write_files(result.decisions, args.out)
    except OSError as exc:
        return fail(PROG, f'cannot write the results: {exc}')
    print(f'wrote {csv_path} and {png_path}')
    for line in bench.target_lines(result.decisions):
        print(line)
    return 0
