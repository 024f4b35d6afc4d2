"""``selfstab experiment lander-eval``: the command line of ``experiments/lander_eval.py``."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab experiment lander-eval'


def parser() -> Parser:
    """The options of ``selfstab experiment lander-eval``."""
    from selfstab_ros.experiments import lander_eval as le
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    p = Parser(PROG, le.__doc__, paragraphs=1)
    p.add_argument('--envs', nargs='+', default=list(ENV_KINDS), metavar='ENV',
                   help=f'lander simulations, of {", ".join(ENV_KINDS)} (default: all; gym '
                   'with --quick)')
    p.add_argument('--scenarios', nargs='+', metavar='SCENARIO',
                   help=f'of {", ".join(le.SCENARIOS)} (default: shoves gusts; shoves with '
                   '--quick or --fault)')
    p.add_argument('--policies', nargs='+', default=list(le.POLICIES), metavar='POLICY',
                   help=f'nominal policies, of {", ".join(le.POLICIES)}')
    p.add_argument('--strategies', nargs='+', default=list(le.STRATEGIES[1:]),
                   metavar='STRATEGY', help='supervised strategies (RL-only always runs)')
    p.add_argument('--episodes', type=positive,
                   help='episodes per cell (default: 100; 3 with --quick)')
    p.add_argument('--seed', type=int, default=30000, help='episode i has seed + i everywhere')
    p.add_argument('--lam', type=float, default=0.2, help='lambda of Z: |x| <= lambda')
    p.add_argument('--nu-baseline', type=positive, default=10,
                   help='nudge period of greedy and lookahead')
    p.add_argument('--nu-plan', type=positive,
                   help="plan's nudge period; its hold follows (default: 4)")
    p.add_argument('--plan-horizon', type=positive, help="plan's horizon (default: 3)")
    p.add_argument('--plan-margin', type=float,
                   help="plan-mi's margin over the best plan to keep the nominal (default: 0.2)")
    p.add_argument('--plan-refit', type=int,
                   help="plan's refit depth (default: 0, one local fit per decision)")
    p.add_argument('--plan-progress', action='store_true',
                   help='keep the nominal only when predicted to end closer to Z '
                   '(nominal_progress)')
    p.add_argument('--plan-safety', action='append', default=[], metavar='TERM',
                   help="an extra safety term 'attribute:low:high:weight', repeated for more "
                   '(default: none)')
    p.add_argument('--model-store', action='store_true',
                   help="plan on the shipped model's transitions instead of recording")
    p.add_argument('--record-episodes', type=positive,
                   help='episodes recorded for the planner (default: 200; 20 with --quick)')
    p.add_argument('--fault', action='store_true',
                   help='every episode with a side engine that fires nothing for a stretch '
                   '(left on even seeds, right on odd): the stuck-engine table; its '
                   'strategies may include shield-off-at-onset and shield-off-at-first-use, '
                   "the shield switched off by the simulator's knowledge of the fault (what "
                   'detection can buy)')
    p.add_argument('--fault-start', type=int, default=30,
                   help='first step of the dead engine (default: 30)')
    p.add_argument('--fault-length', type=positive, default=300,
                   help='steps the engine stays dead (default: 300)')
    p.add_argument('--check', type=int, default=0, metavar='STEPS',
                   help="also run selfstab check from every judged excursion's first state "
                   "of the shield cells (the node's rule on the model it plans on, recoveries "
                   'of at most STEPS steps) and print its prediction beside the episodes '
                   '(default: 0, no check)')
    p.add_argument('--out', type=Path, default=Path('out/lander_eval'),
                   help='folder of the results')
    p.add_argument('--quick', action='store_true',
                   help='gym only, shoves, 3 episodes per cell, 20 recorded episodes')
    p.add_argument('--no-progress', action='store_true', help='no progress bars')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the evaluation; print the table; return the exit code."""
    from selfstab_ros.core.errors import ConfigError, SelfStabError
    from selfstab_ros.core.strategies.cost import SafetyTerm
    from selfstab_ros.experiments import lander_eval as le
    from selfstab_ros.experiments import lander_fault
    from selfstab_ros.supervisor.params import parse_safety_term
    args = parser().parse_args(argv)
    try:
        terms = tuple(SafetyTerm(*parse_safety_term(t)) for t in args.plan_safety)
        scenarios = args.scenarios or (
            ['shoves'] if args.quick or args.fault else ['shoves', 'gusts'])
        fault = (lander_fault.FaultScenario(args.fault_start, args.fault_length)
                 if args.fault else None)
        if args.check < 0:
            raise ConfigError(f'--check takes the steps of a recovery (>= 0), got '
                                f'{args.check}')
        if args.check and fault is not None:
            raise ConfigError('--check is for the table without --fault')
        options = le.Options(
            envs=('gym',) if args.quick else tuple(args.envs),
            scenarios=tuple(scenarios), fault=fault,
            policies=tuple(args.policies), strategies=tuple(args.strategies),
            episodes=args.episodes or (3 if args.quick else 100), seed=args.seed,
            lam=args.lam, nu_baseline=args.nu_baseline, nu_plan=args.nu_plan,
            plan_horizon=args.plan_horizon, plan_margin=args.plan_margin,
            plan_refit=args.plan_refit, plan_progress=args.plan_progress, plan_safety=terms,
            model_store=args.model_store,
            record_episodes=args.record_episodes or (20 if args.quick else 200),
            out=args.out, progress=not args.no_progress, check_steps=args.check)
        print(lander_fault.run(options) if fault is not None else le.run(options))
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
