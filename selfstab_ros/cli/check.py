"""``selfstab check``: the recoverability check (paper eq. 3) of a model.

A grid model is searched exhaustively: every legitimate unsafe cell must reach Z by the moves
Omega knows (the walls of a maze layout known in advance); with --params-file or -p the node's
own decision rule then runs from every legitimate unsafe cell on those moves (what the
configured strategy does: greedy stalls where the search routes around a wall). A continuous
model is checked by sampling, as ``selfstab check continuous`` does; the options below under
"continuous models" are for it. Exit 0 when the condition holds, 1 when it fails, 2 for bad
input.
"""
from __future__ import annotations

from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, Parser, fail

PROG = 'selfstab check'


def parser() -> Parser:
    """The options of ``selfstab check``."""
    from selfstab_ros.cli.check_continuous import add_options
    p = Parser(PROG, __doc__)
    p.add_argument('model', help='SafetyModel file (.npz)')
    p.add_argument('--layout', help='maze layout (name like "walls" or a file) whose walls are '
                   'known in advance (default: no walls)')
    add_options(p.add_argument_group('continuous models'))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; exit 0 when the condition holds, 1 when it fails, 2 on bad input."""
    from selfstab_ros.cli import check_continuous
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.core.model import SafetyModel
    p = parser()
    args = p.parse_args(argv)
    try:
        model = SafetyModel.load(args.model)
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    continuous = model.changes.to_dict().get('type') != 'grid'
    grid_options = ('params_file', 'param', 'strategy', 'nudge_period', 'max_steps')
    given = [f'--{name.replace("_", "-")}' for name in check_continuous.OPTIONS
             if getattr(args, name) != p.get_default(name) and name not in grid_options]
    if continuous:
        if args.layout:
            return fail(PROG, f'{args.model} is a continuous model: --layout is for grid models')
        return check_continuous.run(args, PROG)
    if given:
        return fail(PROG, f'{args.model} is a grid model: {" ".join(given)} are for continuous '
                    'models')
    from selfstab_ros.tools import check_continuous as continuous_tool
    from selfstab_ros.tools.check import check_grid_model, simulate_grid_model
    try:
        report = check_grid_model(model, args.layout)
        simulated = None
        if args.params_file or args.param or args.strategy or args.nudge_period:
            overrides = continuous_tool.parse_rules(args.param)
            overrides.update({k: v for k, v in (('strategy', args.strategy),
                                                ('nudge_period', args.nudge_period))
                              if v is not None})
            simulated = simulate_grid_model(model, args.layout, params_file=args.params_file,
                                            overrides=overrides, max_steps=args.max_steps)
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    print(report.to_text())
    if simulated is not None:
        print(f"the node's decision rule (strategy {simulated.strategy!r}) from every "
              f'legitimate unsafe cell: {simulated.recovered} of {simulated.samples} reach Z '
              f'({100 * simulated.share:.1f}%)')
        for reason, n in sorted(simulated.failures.items(), key=lambda kv: -kv[1]):
            print(f'  not recovered ({reason}): {n}')
    return 0 if report.holds and (simulated is None or simulated.holds) else FAILED
