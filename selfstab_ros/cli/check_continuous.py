"""``selfstab check continuous``: the sampled recoverability check (eq. 3) of continuous models."""
from __future__ import annotations

import argparse
from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, Parser, fail, positive

PROG = 'selfstab check continuous'
#: the options of the sampled check, by destination: ``selfstab check`` takes them too
OPTIONS = ('params_file', 'param', 'predictor', 'starts', 'samples', 'max_steps', 'seed',
           'strategy', 'nudge_period')


def add_options(p: argparse.ArgumentParser) -> None:
    """Add the sampled check's options (``selfstab check`` passes them on for such a model)."""
    from selfstab_ros.tools import check_continuous as tool
    p.add_argument('--params-file', help="the supervisor's params file: the check builds "
                   "the node's decision rule from it (strategy and its plan.*/value.*, "
                   'nudge_period, exit_hysteresis, max_nudges, safe_low/high, metric, the '
                   "stop and hold commands; default: the parameters' defaults)")
    p.add_argument('-p', '--param', action='append', metavar='NAME:=VALUE',
                   help='override one parameter as ros2 run does (-p strategy:=value -p '
                   'value.hold:=5), repeated for more (default: none)')
    p.add_argument('--predictor', choices=tool.PREDICTORS, default='auto',
                   help='the one-step model the recoveries are played on (auto: what the '
                   'strategy itself believes)')
    p.add_argument('--starts', choices=tool.STARTS, default='box',
                   help='where recoveries start: drawn in L outside Z (box), or recorded '
                   'states in L outside Z (recorded: where the robot has really been)')
    p.add_argument('--samples', type=positive, default=500,
                   help='legitimate unsafe states drawn (or recorded ones taken)')
    p.add_argument('--max-steps', type=positive, default=200,
                   help='control steps a recovery may take')
    p.add_argument('--seed', type=int, default=0, help='seed of the samples')
    p.add_argument('--strategy', help='override the params file strategy (default: the '
                   "params file's)")
    p.add_argument('--nudge-period', type=positive,
                   help="override nudge_period (default: the params file's)")


def parser() -> Parser:
    """The options of ``selfstab check continuous``."""
    from selfstab_ros.tools import check_continuous as tool
    p = Parser(PROG, tool.__doc__)
    p.add_argument('model', help='SafetyModel file (.npz)')
    add_options(p)
    return p


def run(args: argparse.Namespace, prog: str = PROG) -> int:
    """Run the check of ``args`` (parsed by :func:`parser`, or by ``selfstab check``'s)."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.tools import check_continuous as tool
    try:
        overrides = tool.parse_rules(args.param)
        overrides.update({k: v for k, v in (('strategy', args.strategy),
                                            ('nudge_period', args.nudge_period))
                          if v is not None})
        report = tool.run(args.model, params_file=args.params_file, predictor=args.predictor,
                          samples=args.samples, max_steps=args.max_steps, seed=args.seed,
                          overrides=overrides, start_from=args.starts)
    except (SelfStabError, OSError) as exc:
        return fail(prog, exc)
    print(report.to_text())
    return 0 if report.holds else FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; exit 0 when eq. 3 holds on the samples, 1 when not, 2 on bad input."""
    return run(parser().parse_args(argv))
