"""``selfstab check``: the recoverability check (paper eq. 3) of a model.

A grid model is searched exhaustively: every legitimate unsafe cell must reach Z by the moves
Omega knows (the walls of a maze layout known in advance). A continuous model is checked by
sampling, as ``selfstab check continuous`` does; the options below under "continuous models"
are for it. Exit 0 when the condition holds, 1 when it fails, 2 for bad input.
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
    given = [f'--{name.replace("_", "-")}' for name in check_continuous.OPTIONS
             if getattr(args, name) != p.get_default(name)]
    if continuous:
        if args.layout:
            return fail(PROG, f'{args.model} is a continuous model: --layout is for grid models')
        return check_continuous.run(args, PROG)
    if given:
        return fail(PROG, f'{args.model} is a grid model: {" ".join(given)} are for continuous '
                    'models')
    from selfstab_ros.tools.check import check_grid_model
    try:
        report = check_grid_model(model, args.layout)
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    print(report.to_text())
    return 0 if report.holds else FAILED
