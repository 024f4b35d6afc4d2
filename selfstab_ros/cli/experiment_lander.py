"""``selfstab experiment lander``: the command line of :mod:`selfstab_ros.experiments.lander`."""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from selfstab_ros.commandline import Parser, fail, positive

if TYPE_CHECKING:
    from selfstab_ros.experiments.lander import Options

PROG = 'selfstab experiment lander'


def parser() -> Parser:
    """The options of ``selfstab experiment lander``."""
    from selfstab_ros.experiments import lander as experiment
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    p = Parser(PROG, experiment.__doc__, paragraphs=1)
    p.add_argument('--env', choices=ENV_KINDS, default='gym', help='the lander simulation')
    p.add_argument('--seed', type=int, default=20000,
                   help='first episode seed; episode i uses seed + i in every cell')
    p.add_argument('--out', type=Path, default=Path('out/lander'),
                   help='folder of the CSV files and figures')
    p.add_argument('--quick', action='store_true', help='a small grid, 4 episodes per cell')
    p.add_argument('--episodes', type=positive,
                   help='episodes per cell (default: 100; 4 with --quick)')
    p.add_argument('--policies', nargs='+', default=['dqn', 'heuristic'], metavar='POLICY',
                   help='nominal policies, of dqn, heuristic')
    p.add_argument('--strategies', nargs='+', default=['greedy', 'lookahead'],
                   metavar='STRATEGY', help='recovery strategies')
    p.add_argument('--weights', nargs='+', default=['x', 'all'], metavar='WEIGHTS',
                   help='metric weightings, of x, all')
    p.add_argument('--lambdas', type=float, nargs='+', metavar='LAMBDA',
                   help=f'lambdas of Z (default: {" ".join(map(str, experiment.FULL_LAMBDAS))}; '
                   f'{" ".join(map(str, experiment.QUICK_LAMBDAS))} with --quick)')
    p.add_argument('--nus', type=positive, nargs='+', metavar='NU',
                   help=f'nudge periods (default: {" ".join(map(str, experiment.FULL_NUS))}; '
                   f'{" ".join(map(str, experiment.QUICK_NUS))} with --quick)')
    p.add_argument('--policy-file', type=Path,
                   help='DQN policy file (default: the shipped one of --env)')
    p.add_argument('--safety-file', type=Path,
                   help='SafetyModel file (default: the shipped one of --env)')
    p.add_argument('--gust-probability', type=float, default=0.01,
                   help='gust probability per step')
    p.add_argument('--gust-low', type=float, default=0.2, help='smallest |kick| of vx')
    p.add_argument('--gust-high', type=float, default=0.5, help='largest |kick| of vx')
    p.add_argument('--gust-lambda', type=float, default=0.2,
                   help='lambda of the gust comparison')
    p.add_argument('--gust-nus', type=positive, nargs='+', metavar='NU',
                   help='nudge periods of the gust comparison (default: --nus)')
    p.add_argument('--gust-variant', metavar='STRATEGY/WEIGHTS',
                   help='variant of the gust comparison (default: the best at --gust-lambda)')
    p.add_argument('--no-gusts', action='store_true', help='skip the gust comparison')
    p.add_argument('--gusts-only', action='store_true',
                   help='skip the lambda x nu sweep (needs --gust-variant)')
    p.add_argument('--replot', action='store_true',
                   help="only redraw the figures from --out's lander_sweep.csv")
    p.add_argument('--no-progress', action='store_true', help='no progress bars')
    return p


def _options(args: argparse.Namespace) -> Options:
    from selfstab_ros.experiments import lander as experiment
    quick = args.quick
    return experiment.Options(
        env=args.env, seed=args.seed, out=args.out,
        episodes=args.episodes or (4 if quick else 100),
        policies=tuple(args.policies), strategies=tuple(args.strategies),
        weights=tuple(args.weights),
        lambdas=tuple(args.lambdas) if args.lambdas else (
            experiment.QUICK_LAMBDAS if quick else experiment.FULL_LAMBDAS),
        nus=tuple(args.nus) if args.nus else (
            experiment.QUICK_NUS if quick else experiment.FULL_NUS),
        policy_file=args.policy_file, safety_file=args.safety_file,
        gust_probability=args.gust_probability, gust_low=args.gust_low,
        gust_high=args.gust_high, gust_lambda=args.gust_lambda,
        gust_nus=tuple(args.gust_nus) if args.gust_nus else None,
        gust_variant=args.gust_variant, gusts=not args.no_gusts, gusts_only=args.gusts_only,
        progress=not args.no_progress)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep and the gust comparison (or only redraw); return the process exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import lander as experiment
    args = parser().parse_args(argv)
    for path in (args.policy_file, args.safety_file):
        if path is not None and not path.is_file():
            return fail(PROG, f'{path}: no such file')
    try:
        if args.replot:
            experiment.replot(args.out)
            return 0
        print(experiment.run(_options(args)))
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
