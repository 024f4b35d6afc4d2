"""``selfstab reindex``: the command line of :mod:`selfstab_ros.recording.reindex`."""
from __future__ import annotations

import sys
from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, Parser, fail

PROG = 'selfstab reindex'


def parser() -> Parser:
    """The options of ``selfstab reindex``."""
    from selfstab_ros.recording import reindex as tool
    p = Parser(PROG, tool.__doc__)
    p.add_argument('path', help='a .mcap file or a bag folder')
    p.add_argument('--no-backup', action='store_true', help='do not keep <file>.orig')
    p.add_argument('--allow-damaged', action='store_true',
                   help='rewrite a damaged file from what is readable (the rest is dropped)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``selfstab reindex``: 0 ok, 1 a damaged input refused, 2 bad input."""
    from selfstab_ros.recording import reindex as tool
    from selfstab_ros.recording.damage import DamagedLogError
    from selfstab_ros.recording.errors import RecordingError
    a = parser().parse_args(argv)
    try:
        result = tool.reindex(a.path, backup=not a.no_backup, allow_damaged=a.allow_damaged)
    except DamagedLogError as exc:
        return fail(PROG, exc, FAILED)
    except RecordingError as exc:
        return fail(PROG, exc)
    for problem in result.problems:
        print(f'{PROG}: dropped: {problem}', file=sys.stderr)
    for f in result.rewritten:
        print(f'rewrote {f} (summary, indexes, statistics, footer)'
              + ('' if a.no_backup else f'; original kept as {f.name}.orig'))
    for f in result.untouched:
        print(f'{f} is complete; left as it is')
    if result.metadata_file is not None:
        print(f'wrote {result.metadata_file}')
    print(f'{result.messages} messages')
    return 0
