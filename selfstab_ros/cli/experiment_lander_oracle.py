"""``selfstab experiment lander-oracle``: the command line of ``experiments/lander_oracle.py``."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from selfstab_ros.experiments import lander_oracle as lo
    p = argparse.ArgumentParser(prog='selfstab experiment lander-oracle',
                                description=(lo.__doc__ or '').split('\n\n')[0])
    p.add_argument('--envs', default='gym', help='comma list of gym, bullet')
    p.add_argument('--scenarios', default='shoves,gusts')
    p.add_argument('--policies', default='dqn,early,heuristic')
    p.add_argument('--strategies', default='rl-only,plan-mi',
                   help='strategies whose excursions are judged (rl-only is not implied)')
    p.add_argument('--episodes', type=int, default=None, help='episodes per cell (default 30)')
    p.add_argument('--seed', type=int, default=30000, help="lander-eval's: episode i has seed + i")
    p.add_argument('--lam', type=float, default=0.2)
    p.add_argument('--record-episodes', type=int, default=None,
                   help="episodes recorded for plan's store (default 200)")
    p.add_argument('--rollouts', type=int, default=None,
                   help='the most candidates per excursion (default 64)')
    p.add_argument('--horizon', type=int, default=None,
                   help='the most steps per candidate (default 250)')
    p.add_argument('--hold', type=int, default=None, help='steps an action is held (default 5)')
    p.add_argument('--out', type=Path, default=Path('out/lander_oracle'))
    p.add_argument('--quick', action='store_true',
                   help='shoves, 2 episodes per cell, 20 recorded episodes, 8 candidates')
    p.add_argument('--no-progress', action='store_true')
    return p.parse_args(list(argv) if argv is not None else None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the oracle; print the table; return the exit code."""
    import dataclasses

    from selfstab_ros.experiments import lander_oracle as lo
    args = _parse(argv)
    budget = lo.QUICK_BUDGET if args.quick else lo.OracleBudget()
    given = {k: v for k, v in (('rollouts', args.rollouts), ('horizon', args.horizon),
                               ('hold', args.hold)) if v is not None}
    try:
        budget = dataclasses.replace(budget, **given)
        options = lo.Options(
            envs=tuple(args.envs.split(',')),
            scenarios=('shoves',) if args.quick else tuple(args.scenarios.split(',')),
            policies=tuple(args.policies.split(',')),
            strategies=tuple(args.strategies.split(',')),
            episodes=args.episodes or (2 if args.quick else 30), seed=args.seed, lam=args.lam,
            record_episodes=args.record_episodes or (20 if args.quick else 200), budget=budget,
            out=args.out, progress=not args.no_progress)
        print(lo.run(options))
    except (SelfStabError, OSError) as exc:
        print(f'selfstab experiment lander-oracle: {exc}', file=sys.stderr)
        return 2
    return 0
