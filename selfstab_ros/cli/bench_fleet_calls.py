"""``selfstab bench fleet-calls``: command line of :mod:`selfstab_ros.benchmarks.fleet_calls`."""
from __future__ import annotations

from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, Parser, fail, positive

PROG = 'selfstab bench fleet-calls'


def parser() -> Parser:
    """The options of ``selfstab bench fleet-calls``."""
    from selfstab_ros.benchmarks import fleet_calls as bench
    p = Parser(PROG, bench.__doc__)
    p.add_argument('--robots', type=positive, default=100, help='supervisors in the process')
    p.add_argument('--rounds', type=positive, default=40,
                   help='passes over all robots per child process')
    p.add_argument('--repeats', type=positive, default=2, help='child processes measured')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Measure the per-state Python of N supervisors in one process; print the table."""
    from selfstab_ros.benchmarks import fleet_calls as bench
    args = parser().parse_args(argv)
    try:
        lines = bench.compare(args.robots, args.rounds, args.repeats,
                              say=lambda line: print(line, flush=True))
    except RuntimeError as exc:  # a child that failed: the measurement could not be made
        return fail(PROG, exc, FAILED)
    print('\n'.join(lines))
    return 0
