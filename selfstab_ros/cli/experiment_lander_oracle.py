"""``selfstab experiment lander-oracle``: the command line of ``experiments/lander_oracle.py``."""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab experiment lander-oracle'


def parser() -> Parser:
    """The options of ``selfstab experiment lander-oracle``."""
    from selfstab_ros.experiments import lander_oracle as lo
    budget = lo.OracleBudget()
    p = Parser(PROG, lo.__doc__, paragraphs=1)
    p.add_argument('--envs', nargs='+', default=['gym'], metavar='ENV',
                   help='lander simulations, of gym, bullet')
    p.add_argument('--scenarios', nargs='+', default=['shoves', 'gusts'], metavar='SCENARIO',
                   help='of shoves, gusts (default: shoves gusts; shoves with --quick)')
    p.add_argument('--policies', nargs='+', default=['dqn', 'early', 'heuristic'],
                   metavar='POLICY', help='nominal policies')
    p.add_argument('--strategies', nargs='+', default=['rl-only', 'plan-mi'], metavar='STRATEGY',
                   help='strategies whose excursions are judged (rl-only is not implied)')
    p.add_argument('--episodes', type=positive,
                   help='episodes per cell (default: 30; 2 with --quick)')
    p.add_argument('--seed', type=int, default=30000,
                   help="lander-eval's: episode i has seed + i")
    p.add_argument('--lam', type=float, default=0.2, help='lambda of Z: |x| <= lambda')
    p.add_argument('--record-episodes', type=positive,
                   help="episodes recorded for plan's store (default: 200; 20 with --quick)")
    p.add_argument('--rollouts', type=positive,
                   help=f'the most candidates per excursion (default: {budget.rollouts}; '
                   f'{lo.QUICK_BUDGET.rollouts} with --quick)')
    p.add_argument('--horizon', type=positive,
                   help=f'the most steps per candidate (default: {budget.horizon}; '
                   f'{lo.QUICK_BUDGET.horizon} with --quick)')
    p.add_argument('--hold', type=positive,
                   help=f'steps an action is held (default: {budget.hold})')
    p.add_argument('--out', type=Path, default=Path('out/lander_oracle'),
                   help='folder of the results')
    p.add_argument('--quick', action='store_true',
                   help='shoves, 2 episodes per cell, 20 recorded episodes, 8 candidates')
    p.add_argument('--no-progress', action='store_true', help='no progress bars')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the oracle; print the table; return the exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import lander_oracle as lo
    args = parser().parse_args(argv)
    budget = lo.QUICK_BUDGET if args.quick else lo.OracleBudget()
    given = {k: v for k, v in (('rollouts', args.rollouts), ('horizon', args.horizon),
                               ('hold', args.hold)) if v is not None}
    try:
        budget = dataclasses.replace(budget, **given)
        options = lo.Options(
            envs=tuple(args.envs),
            scenarios=('shoves',) if args.quick else tuple(args.scenarios),
            policies=tuple(args.policies), strategies=tuple(args.strategies),
            episodes=args.episodes or (2 if args.quick else 30), seed=args.seed, lam=args.lam,
            record_episodes=args.record_episodes or (20 if args.quick else 200), budget=budget,
            out=args.out, progress=not args.no_progress)
        print(lo.run(options))
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
