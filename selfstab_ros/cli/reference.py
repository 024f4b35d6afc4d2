"""The command reference of docs/cli.md, generated from the commands' own ``--help``.

``python -m selfstab_ros.cli.reference --write docs/cli.md`` replaces everything after the
reference marker of docs/cli.md with every command's help as ``selfstab COMMAND --help`` prints
it (at 100 columns); without ``--write`` it prints the reference. ``test_reference`` fails when
docs/cli.md is not what this writes.
"""
from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

from selfstab_ros.cli import COMMANDS, GROUPS
from selfstab_ros.cli import main as selfstab
from selfstab_ros.commandline import Parser, fail

PROG = 'python -m selfstab_ros.cli.reference'
#: The line after which docs/cli.md is generated.
MARKER = '<!-- The reference below is generated: python -m selfstab_ros.cli.reference --write ' \
         'docs/cli.md -->'
COLUMNS = '100'


@contextlib.contextmanager
def _columns() -> Iterator[None]:
    """Wrap the help at :data:`COLUMNS` (argparse reads $COLUMNS), wherever it is generated."""
    before = os.environ.get('COLUMNS')
    os.environ['COLUMNS'] = COLUMNS
    try:
        yield
    finally:
        if before is None:
            del os.environ['COLUMNS']
        else:
            os.environ['COLUMNS'] = before


def help_of(words: Sequence[str]) -> str:
    """What ``selfstab WORDS`` prints on stdout (a ``--help``), at the reference's width."""
    out = io.StringIO()
    with _columns(), contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        selfstab(list(words))
    return out.getvalue().rstrip('\n')


def reference() -> str:
    """The reference: ``selfstab --help``, each group's, then each command's help."""
    sections = ['## Reference', '', '### selfstab', '', '```text', help_of(['--help']), '```']
    for group in GROUPS:
        sections += ['', f'### selfstab {group}', '', '```text',
                     help_of([group, '--help']), '```']
    for name in COMMANDS:
        sections += ['', f'### selfstab {name}', '', '```text',
                     help_of([*name.split(), '--help']), '```']
        if name == 'call':
            sections += _subcommands(name, ('save-model', 'enable', 'learn', 'lifecycle get',
                                            'lifecycle set'))
        if name == 'model':
            sections += _subcommands(name, ('init', 'info', 'merge'))
    return '\n'.join(sections) + '\n'


def _subcommands(name: str, subs: Sequence[str]) -> list[str]:
    out = []
    for sub in subs:
        out += ['', f'#### selfstab {name} {sub}', '', '```text',
                help_of([*name.split(), *sub.split(), '--help']), '```']
    return out


def with_reference(doc: str) -> str:
    """``doc`` with everything after the marker replaced by :func:`reference`."""
    head, found, _ = doc.partition(MARKER)
    if not found:
        raise ValueError(f'no reference marker in the document: {MARKER}')
    return f'{head}{MARKER}\n\n{reference()}'


def main(argv: Sequence[str] | None = None) -> int:
    """Print the reference, or write it into a document after its marker."""
    p = Parser(PROG, __doc__, paragraphs=1)
    p.add_argument('--write', type=Path, metavar='DOC',
                   help='rewrite DOC after its reference marker (default: print the reference)')
    args = p.parse_args(argv)
    if args.write is None:
        print(reference(), end='')
        return 0
    try:
        args.write.write_text(with_reference(args.write.read_text(encoding='utf-8')),
                              encoding='utf-8')
    except (OSError, ValueError) as exc:
        return fail(PROG, exc)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
