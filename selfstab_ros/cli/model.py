"""``selfstab model``: the command line of :mod:`selfstab_ros.tools.model`."""
from __future__ import annotations

import argparse
from collections.abc import Sequence

from selfstab_ros.commandline import Parser, fail

PROG = 'selfstab model'


def _init(args: argparse.Namespace) -> None:
    from selfstab_ros.tools.model import init_model, init_text
    print(init_text(*init_model(args.spec, args.output)))


def _info(args: argparse.Namespace) -> None:
    from selfstab_ros.core.model import SafetyModel
    from selfstab_ros.tools.model import info_text
    print(info_text(SafetyModel.load(args.model), args.model))


def _merge(args: argparse.Namespace) -> None:
    from selfstab_ros.tools.model import merge_files
    merged, written = merge_files(args.models, args.output)
    print(f'wrote {written}: {len(args.models)} models, '
          f'{int(merged.omega.transitions.sum())} transitions, |Psi| {len(merged.visited)}')


def parser() -> Parser:
    """The subcommands of ``selfstab model``."""
    from selfstab_ros.tools import model as tool
    parser = Parser(PROG, tool.__doc__)
    sub = parser.add_subparsers(dest='command', required=True, metavar='{init,info,merge}')
    p = sub.add_parser('init', help='create an empty model from a spec file',
                       description='Create an empty model (no transitions) from a spec file.')
    p.add_argument('spec', help='model spec (YAML; docs/onboarding.md)')
    p.add_argument('-o', '--output', required=True, help='model file to write (.npz)')
    p.set_defaults(run=_init)
    p = sub.add_parser('info', help='describe a model',
                       description='Describe a model: its state space, regions, Omega and Psi.')
    p.add_argument('model', help='model file (.npz)')
    p.set_defaults(run=_info)
    p = sub.add_parser('merge', help='merge learned models (same spec)',
                       description='Merge learned models of the same spec into one.')
    p.add_argument('models', nargs='+', help='model files (.npz), merged in this order')
    p.add_argument('-o', '--output', required=True, help='model file to write (.npz)')
    p.set_defaults(run=_merge)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``selfstab model init|info|merge``; exit 2 with one line for bad input."""
    from selfstab_ros.core.errors import SelfStabError
    args = parser().parse_args(argv)
    try:
        args.run(args)
    except (SelfStabError, OSError) as exc:
        return fail(f'{PROG} {args.command}', exc)
    return 0
