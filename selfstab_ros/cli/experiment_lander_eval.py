"""``selfstab experiment lander-eval``: the command line of ``experiments/lander_eval.py``."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from selfstab_ros.experiments import lander_eval as le
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    p = argparse.ArgumentParser(prog='selfstab experiment lander-eval',
                                description=(le.__doc__ or '').split('\n\n')[0])
    p.add_argument('--envs', default='gym,bullet', help=f'comma list of {list(ENV_KINDS)}')
    p.add_argument('--scenarios', default='shoves,gusts', help=f'of {list(le.SCENARIOS)}')
    p.add_argument('--policies', default=','.join(le.POLICIES))
    p.add_argument('--strategies', default=','.join(le.STRATEGIES[1:]),
                   help='supervised strategies (RL-only always runs)')
    p.add_argument('--episodes', type=int, default=None, help='episodes per cell (default 100)')
    p.add_argument('--seed', type=int, default=30000, help='episode i has seed + i everywhere')
    p.add_argument('--lam', type=float, default=0.2, help='lambda of Z: |x| <= lambda')
    p.add_argument('--nu-baseline', type=int, default=10,
                   help='nudge period of greedy and lookahead')
    p.add_argument('--nu-plan', type=int, default=None,
                   help="plan's nudge period; its hold follows (default 4)")
    p.add_argument('--plan-horizon', type=int, default=None, help="plan's horizon (default 3)")
    p.add_argument('--plan-margin', type=float, default=None,
                   help="plan-mi's margin over the best plan to keep the nominal (default 0.2)")
    p.add_argument('--plan-refit', type=int, default=None,
                   help="plan's refit depth (default 0: one local fit per decision)")
    p.add_argument('--plan-progress', action='store_true',
                   help='keep the nominal only when predicted to end closer to Z '
                   '(nominal_progress)')
    p.add_argument('--plan-safety', action='append', default=[],
                   help="an extra safety term 'attribute:low:high:weight' (repeat)")
    p.add_argument('--model-store', action='store_true',
                   help="plan on the shipped model's transitions instead of recording")
    p.add_argument('--record-episodes', type=int, default=None,
                   help='episodes recorded for the planner (default 200)')
    p.add_argument('--out', type=Path, default=Path('out/lander_eval'))
    p.add_argument('--quick', action='store_true',
                   help='gym only, shoves, 3 episodes per cell, 20 recorded episodes')
    p.add_argument('--no-progress', action='store_true')
    return p.parse_args(list(argv) if argv is not None else None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the evaluation; print the table; return the exit code."""
    from selfstab_ros.core.strategies.cost import SafetyTerm
    from selfstab_ros.experiments import lander_eval as le
    from selfstab_ros.supervisor.params import parse_safety_term
    args = _parse(argv)
    try:
        terms = tuple(SafetyTerm(*parse_safety_term(t)) for t in args.plan_safety)
    except SelfStabError as exc:
        print(f'selfstab experiment lander-eval: {exc}', file=sys.stderr)
        return 1
    options = le.Options(
        envs=('gym',) if args.quick else tuple(args.envs.split(',')),
        scenarios=('shoves',) if args.quick else tuple(args.scenarios.split(',')),
        policies=tuple(args.policies.split(',')), strategies=tuple(args.strategies.split(',')),
        episodes=args.episodes or (3 if args.quick else 100), seed=args.seed, lam=args.lam,
        nu_baseline=args.nu_baseline, nu_plan=args.nu_plan, plan_horizon=args.plan_horizon,
        plan_margin=args.plan_margin, plan_refit=args.plan_refit,
        plan_progress=args.plan_progress, plan_safety=terms, model_store=args.model_store,
        record_episodes=args.record_episodes or (20 if args.quick else 200), out=args.out,
        progress=not args.no_progress)
    try:
        print(le.run(options))
    except (SelfStabError, OSError) as exc:
        print(f'selfstab experiment lander-eval: {exc}', file=sys.stderr)
        return 2
    return 0
