"""``selfstab experiment lander``: the command line of :mod:`selfstab_ros.experiments.lander`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from selfstab_ros.core.errors import SelfStabError

if TYPE_CHECKING:
    from selfstab_ros.experiments.lander import Options


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from selfstab_ros.experiments import lander as experiment
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    parser = argparse.ArgumentParser(prog='selfstab experiment lander',
                                     description=(experiment.__doc__ or '').split('\n\n')[0])
    parser.add_argument('--env', choices=ENV_KINDS, default='gym')
    parser.add_argument('--seed', type=int, default=20000,
                        help='first episode seed; episode i uses seed + i in every cell')
    parser.add_argument('--out', type=Path, default=Path('out/lander'))
    parser.add_argument('--quick', action='store_true', help='a small grid, a few episodes')
    parser.add_argument('--episodes', type=int, default=None, help='episodes per cell')
    parser.add_argument('--policies', default=None, help='comma list of dqn,heuristic')
    parser.add_argument('--strategies', default='greedy,lookahead')
    parser.add_argument('--weights', default='x,all')
    parser.add_argument('--lambdas', default=None, help='comma list (default: built-in grid)')
    parser.add_argument('--nus', default=None, help='comma list (default: built-in grid)')
    parser.add_argument('--policy-file', type=Path, default=None)
    parser.add_argument('--safety-file', type=Path, default=None)
    parser.add_argument('--gust-probability', type=float, default=0.01,
                        help='gust probability per step')
    parser.add_argument('--gust-low', type=float, default=0.2, help='smallest |kick| of vx')
    parser.add_argument('--gust-high', type=float, default=0.5, help='largest |kick| of vx')
    parser.add_argument('--gust-lambda', type=float, default=0.2,
                        help='lambda of the gust comparison')
    parser.add_argument('--gust-nus', default=None,
                        help='comma list of nu for the gust comparison (default: --nus)')
    parser.add_argument('--gust-variant', default=None, metavar='STRATEGY/WEIGHTS',
                        help='variant of the gust comparison (default: best at --gust-lambda)')
    parser.add_argument('--no-gusts', action='store_true', help='skip the gust comparison')
    parser.add_argument('--gusts-only', action='store_true',
                        help='skip the lambda x nu sweep (needs --gust-variant)')
    parser.add_argument('--replot', action='store_true',
                        help="only redraw the figures from --out's lander_sweep.csv")
    parser.add_argument('--no-progress', action='store_true')
    return parser.parse_args(list(argv) if argv is not None else None)


def _options(args: argparse.Namespace) -> Options:
    from selfstab_ros.experiments import lander as experiment
    quick = args.quick
    return experiment.Options(
        env=args.env, seed=args.seed, out=args.out,
        episodes=args.episodes or (4 if quick else 100),
        policies=tuple(args.policies.split(',')) if args.policies else ('dqn', 'heuristic'),
        strategies=tuple(args.strategies.split(',')), weights=tuple(args.weights.split(',')),
        lambdas=tuple(float(x) for x in args.lambdas.split(',')) if args.lambdas else (
            experiment.QUICK_LAMBDAS if quick else experiment.FULL_LAMBDAS),
        nus=tuple(int(x) for x in args.nus.split(',')) if args.nus else (
            experiment.QUICK_NUS if quick else experiment.FULL_NUS),
        policy_file=args.policy_file, safety_file=args.safety_file,
        gust_probability=args.gust_probability, gust_low=args.gust_low,
        gust_high=args.gust_high, gust_lambda=args.gust_lambda,
        gust_nus=tuple(int(x) for x in args.gust_nus.split(',')) if args.gust_nus else None,
        gust_variant=args.gust_variant, gusts=not args.no_gusts, gusts_only=args.gusts_only,
        progress=not args.no_progress)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep and the gust comparison (or only redraw); return the process exit code."""
    from selfstab_ros.experiments import lander as experiment
    args = _parse(argv)
    try:
        if args.replot:
            experiment.replot(args.out)
            return 0
        print(experiment.run(_options(args)))
    except (SelfStabError, OSError) as exc:
        print(f'selfstab experiment lander: {exc}', file=sys.stderr)
        return 2
    return 0
