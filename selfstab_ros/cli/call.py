"""``selfstab call``: the command line of :mod:`selfstab_ros.ros.call`."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

from selfstab_ros.commandline import FAILED, Parser, fail
from selfstab_ros.ros import call as tool

PROG = 'selfstab call'

_Run = Callable[[tool.ServiceCaller, argparse.Namespace], tuple[bool, str]]


def _bool(text: str) -> bool:
    try:
        return tool.parse_bool(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _set_bool(service: str) -> _Run:
    return lambda caller, a: tool.set_bool(caller, a.node, service, a.value, a.timeout)


def parser() -> Parser:
    """The options and subcommands of ``selfstab call``."""
    parser = Parser(PROG, tool.__doc__)
    node_help = 'fully qualified supervisor node name (default: /supervisor)'
    timeout_help = 'seconds to wait for the service (default: 5)'
    parser.add_argument('--node', default='/supervisor', help=node_help)
    parser.add_argument('--timeout', type=float, default=5.0, help=timeout_help)
    # The same two options after the command too (`call lifecycle get --node /r1/supervisor`):
    # suppressed defaults, so a value given before the command is kept when none comes after.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--node', default=argparse.SUPPRESS, help=node_help)
    common.add_argument('--timeout', type=float, default=argparse.SUPPRESS, help=timeout_help)
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('save-model', help='write the model (save_path, else model_path)',
                   parents=[common]) \
        .set_defaults(run=lambda caller, a: tool.save_model(caller, a.node, a.timeout))
    for name, text in (('enable', 'supervise (true) or pass the nominal through (false)'),
                       ('learn', 'learn Omega and Psi online (true) or not (false)')):
        p = sub.add_parser(name, help=text, parents=[common])
        p.add_argument('value', type=_bool, help='true or false')
        p.set_defaults(run=_set_bool(name))
    life = sub.add_parser('lifecycle', help='get or change the lifecycle state')
    life_sub = life.add_subparsers(dest='action', required=True)
    life_sub.add_parser('get', help='print the current state', parents=[common]).set_defaults(
        run=lambda caller, a: tool.get_state(caller, a.node, a.timeout))
    p = life_sub.add_parser('set', help='trigger a transition', parents=[common])
    p.add_argument('transition', choices=tool.TRANSITIONS, help='the lifecycle transition')
    p.set_defaults(run=lambda caller, a: tool.change_state(caller, a.node, a.transition,
                                                           a.timeout))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one service call; exit 0 success, 1 refused, 2 no answer or bad argument."""
    args = parser().parse_args(argv)
    run: _Run = args.run
    caller = tool.ServiceCaller()
    try:
        ok, message = run(caller, args)
    except tool.CallError as exc:
        return fail(PROG, exc)
    finally:
        caller.close()
    print(message)
    return 0 if ok else FAILED
