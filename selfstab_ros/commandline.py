"""What every command line of the package shares: its parser, its exit codes, its errors.

The ``selfstab`` commands (``selfstab_ros/cli/``) and those of ``sim_bridge`` (the demo, the
onboarding example, ``bench sim``) build their options on :class:`Parser`: an error is one line
``PROG: error: ...`` and exit 2, each option's help shows its default, a description taken from
a docstring is plain text. They report a bad input with :func:`fail` and end with one of the
three exit codes. docs/cli.md states the convention and ``test/selfstab_ros/cli/
test_convention.py`` holds every command to it. Nothing here decides anything of a command.
"""
from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import PurePath
from typing import Any, NoReturn

from selfstab_ros.helptext import plain

#: The command did what was asked (and a check it ran holds).
OK = 0
#: A check ran and its verdict is negative: recoverability fails, a damaged log, targets missed.
FAILED = 1
#: A usage or input error: an unknown option, a bad value, a missing or unreadable file.
USAGE = 2

__all__ = ['FAILED', 'OK', 'USAGE', 'Parser', 'error', 'fail', 'show_default']


def show_default(value: Any) -> str:
    """A default as the user would type it: lists space-separated, paths as they are."""
    if isinstance(value, (list, tuple)):
        return ' '.join(show_default(v) for v in value)
    if isinstance(value, PurePath):
        return str(value)
    return str(value)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written (plain text), each option's default after its help."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        default = action.default
        takes_value = action.nargs != 0
        if (takes_value and 'default' not in text and '%(default)' not in text
                and default not in (None, '', argparse.SUPPRESS, [], ()) and not action.required
                and action.option_strings):
            text += f' (default: {show_default(default)})'.replace('%', '%%')
        return text


class Parser(argparse.ArgumentParser):
    """``argparse`` with the house rules: an error is one line ``PROG: error: ...``, exit 2.

    ``description`` may be a docstring: its reST markup is dropped (``plain``) and, with
    ``paragraphs``, only its first paragraphs are kept.
    """

    def __init__(self, prog: str, description: str | None = None, paragraphs: int = 0,
                 **kwargs: Any) -> None:
        """Build the parser; ``kwargs`` go to ``argparse.ArgumentParser``."""
        kwargs.setdefault('formatter_class', HelpFormatter)
        super().__init__(prog=prog, description=plain(description, paragraphs) or None,
                         **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print one line and exit 2 (argparse prints the usage too; the help has it)."""
        self.exit(USAGE, f'{self.prog}: error: {" ".join(message.split())}\n')


def error(prog: str, message: object) -> None:
    """Print ``PROG: error: MESSAGE`` on one line on stderr."""
    print(f'{prog}: error: ' + ' '.join(str(message).split()), file=sys.stderr)


def fail(prog: str, message: object, code: int = USAGE) -> int:
    """Print the error line; return ``code`` (2, a usage or input error, unless told)."""
    error(prog, message)
    return code


def positive(text: str) -> int:
    """``argparse`` type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be at least 1, got {value}')
    return value


def seconds(text: str) -> float:
    """``argparse`` type: a finite number >= 0 (seconds, or a rate where 0 means off)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number of seconds: {text!r}') from None
    if not 0 <= value < float('inf'):
        raise argparse.ArgumentTypeError(f'must be finite and >= 0 seconds, got {text!r}')
    return value


def silence_closed_stdout() -> None:
    """After a ``BrokenPipeError`` on stdout (``... | head``): point it at /dev/null.

    Python would otherwise print a traceback for the flush at exit too; the command then ends
    quietly, as when it runs to the end.
    """
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def argv_list(argv: Sequence[str] | None) -> list[str]:
    """The arguments to parse: ``argv``, or the process's own."""
    return list(sys.argv[1:] if argv is None else argv)
