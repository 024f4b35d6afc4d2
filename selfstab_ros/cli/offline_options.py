"""The options the offline tools share (whatif, learn): where the supervisor's setup comes from.

One option set, the node's own arguments: ``--params-file`` (one or more, later files win) and
``-p NAME:=VALUE`` overrides typed as rcl types them; with neither, the supervisor config
recorded in the log. The parser prints an error as one line ``PROG: error: ...`` and exits 2,
and every option's help shows its default.
"""
from __future__ import annotations

import argparse
import sys
from typing import Any, NoReturn

#: exit codes: done; a check that ran and failed (a damaged log refused); a usage or input error
OK, FAILED, USAGE = 0, 1, 2


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written, each option's default after its help."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        default = action.default
        if (action.nargs != 0 and action.option_strings and '(default' not in text
                and default not in (None, '', argparse.SUPPRESS, [], ())):
            shown = ' '.join(map(str, default)) if isinstance(default, (list, tuple)) \
                else str(default)
            text += f' (default: {shown})'.replace('%', '%%')
        return text


class Parser(argparse.ArgumentParser):
    """argparse whose errors are one line ``PROG: error: ...`` and exit 2."""

    def __init__(self, prog: str, description: str, **kwargs: Any) -> None:
        """Build the parser (plain-text ``description``)."""
        super().__init__(prog=prog, description=description, formatter_class=HelpFormatter,
                         **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print one line and exit 2."""
        self.exit(USAGE, f'{self.prog}: error: {" ".join(message.split())}\n')


def error(prog: str, message: object, code: int = USAGE) -> int:
    """Print ``PROG: error: MESSAGE`` on one line on stderr; return ``code``."""
    print(f'{prog}: error: ' + ' '.join(str(message).split()), file=sys.stderr)
    return code


def write(text: str) -> None:
    """Print to stdout; a closed stdout (``| head``) ends the command quietly."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        raise SystemExit(OK) from None


def add_setup_options(parser: argparse.ArgumentParser) -> None:
    """Add the options that say what the supervisor ran (module docstring)."""
    g = parser.add_argument_group('what the supervisor ran (default: as recorded in the log)')
    g.add_argument('--params-file', nargs='+', action='extend', default=[], metavar='FILE',
                   help="the supervisor's params files, as the node's --ros-args take them "
                   '(later files win; default: the supervisor config recorded in the log)')
    g.add_argument('-p', dest='overrides', nargs='+', action='extend', default=[],
                   metavar='NAME:=VALUE',
                   help='parameter overrides, typed as the node types -p values '
                   '(e.g. -p strategy:=field trigger:=state)')
    g.add_argument('--node-name', default='supervisor',
                   help='the params file section to read, and the recorded supervisor to use '
                   'when the log holds several (a name, or its full name /r0/supervisor)')
    g.add_argument('--state-topic',
                   help='recorded state topic (default: the one the recorded config names, '
                   "else 'state'); a name finds /name or a unique .../name")
    g.add_argument('--nominal-topic',
                   help="recorded policy command (default: as recorded, else 'nominal_cmd')")
    g.add_argument('--allow-damaged', action='store_true',
                   help='use a log the reader reports damaged (what is readable); default: '
                   'refuse it')
