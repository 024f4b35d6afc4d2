"""``selfstab check continuous``: the sampled recoverability check (eq. 3) of continuous models."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; exit 0 when eq. 3 holds on the samples, 1 when not, 2 on bad input."""
    from selfstab_ros.tools import check_continuous as tool
    parser = argparse.ArgumentParser(prog='selfstab check continuous', description=tool.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('model', help='SafetyModel file (.npz)')
    parser.add_argument('--params-file', help="the supervisor's params file (strategy, "
                        'nudge_period, exit_hysteresis, max_nudges, safe_low/high)')
    parser.add_argument('--predictor', choices=tool.PREDICTORS, default='auto')
    parser.add_argument('--samples', type=int, default=500)
    parser.add_argument('--max-steps', type=int, default=200,
                        help='control steps a recovery may take (default 200)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--strategy', help='override the params file strategy')
    parser.add_argument('--nudge-period', type=int, help='override nudge_period')
    args = parser.parse_args(argv)
    try:
        report = tool.run(args.model, params_file=args.params_file, predictor=args.predictor,
                          samples=args.samples, max_steps=args.max_steps, seed=args.seed,
                          overrides={'strategy': args.strategy,
                                     'nudge_period': args.nudge_period})
    except SelfStabError as exc:
        print(f'selfstab check continuous: {exc}', file=sys.stderr)
        return 2
    print(report.to_text())
    return 0 if report.holds else 1
