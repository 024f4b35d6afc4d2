"""``selfstab bench learn``: the command line of :mod:`selfstab_ros.benchmarks.learn_fanout`."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import FAILED, Parser, fail, positive

PROG = 'selfstab bench learn'


def parser() -> Parser:
    """The options of ``selfstab bench learn``."""
    from selfstab_ros.benchmarks import learn_fanout as bench
    p = Parser(PROG, bench.__doc__)
    p.add_argument('--logs', type=positive, default=24, help='number of logs')
    p.add_argument('--steps', type=positive, default=3000, help='control steps per log')
    p.add_argument('--workers', type=positive, nargs='+', default=[1, 2], metavar='N',
                   help='Dask worker counts, each timed against the serial run')
    p.add_argument('--spec', help='model spec of the learned model (default: the shipped '
                   'config/holonomic_spec.yaml)')
    p.add_argument('--params-file', help="the supervisor's params file (default: the shipped "
                   'config/supervisor_holonomic.yaml)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; exit 1 if a fan-out run did not give the serial model."""
    from selfstab_ros.benchmarks import learn_fanout as bench
    from selfstab_ros.core.errors import SelfStabError
    args = parser().parse_args(argv)
    args.spec, args.params_file = args.spec or bench.SPEC, args.params_file or bench.PARAMS
    for path in (args.spec, args.params_file):
        if not Path(path).is_file():
            return fail(PROG, f'{path}: no such file')
    try:
        same = bench.run_benchmark(args.logs, args.steps, args.workers, spec=args.spec,
                                   params_file=args.params_file)
    except SelfStabError as exc:
        return fail(PROG, exc)
    return 0 if same else FAILED
