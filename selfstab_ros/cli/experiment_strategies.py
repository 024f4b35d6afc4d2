"""``selfstab experiment strategies``: greedy vs field recovery (experiments/strategies.py)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab experiment strategies'


def parser() -> Parser:
    """The options of ``selfstab experiment strategies``."""
    from selfstab_ros.experiments import strategies as experiment
    p = Parser(PROG, experiment.__doc__)
    p.add_argument('--mazes', type=positive, default=20, help='random mazes (3 with --quick)')
    p.add_argument('--slip', type=float, nargs='+', default=[0.0, 0.05, 0.1], metavar='P',
                   help='slip probabilities, each in [0, 1] (0 with --quick)')
    p.add_argument('--braid', type=float, default=0.5,
                   help='probability of removing each wall of the spanning-tree maze')
    p.add_argument('--seed', type=int, default=0, help='seed of the mazes and the slips')
    p.add_argument('--out', type=Path, default=Path('out/strategies'),
                   help='folder of recoveries.csv, summary.csv and the figure')
    p.add_argument('--quick', action='store_true', help='3 mazes, no slip')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, print the table, write CSV and PNG."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import strategies as experiment
    args = parser().parse_args(argv)
    if args.quick:
        args.mazes, args.slip = 3, [0.0]
    try:
        done = experiment.run_experiment(args.mazes, args.slip, args.braid, args.seed, args.out)
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    print(experiment.table(done.summary))
    print(f'{args.mazes} mazes, {len(done.rows)} recoveries in {done.seconds:.1f} s; '
          f'wrote {args.out}/')
    return 0
