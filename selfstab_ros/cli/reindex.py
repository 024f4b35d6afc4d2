"""``selfstab reindex``: the command line of :mod:`selfstab_ros.recording.reindex`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from selfstab_ros.recording import reindex as tool
from selfstab_ros.recording.errors import CorruptRecordingError, RecordingError


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``selfstab reindex``: 0 ok, 1 error, 2 corrupt or damaged input."""
    p = argparse.ArgumentParser(prog='selfstab reindex', description=tool.__doc__.split('\n')[0])
    p.add_argument('path', help='a .mcap file or a bag folder')
    p.add_argument('--no-backup', action='store_true', help='do not keep <file>.orig')
    p.add_argument('--allow-damaged', action='store_true',
                   help='rewrite a damaged file from what is readable (the rest is dropped)')
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        result = tool.reindex(a.path, backup=not a.no_backup, allow_damaged=a.allow_damaged)
    except CorruptRecordingError as exc:
        print(f'selfstab reindex: error: {exc}', file=sys.stderr)
        return 2
    except RecordingError as exc:
        print(f'selfstab reindex: {exc}', file=sys.stderr)
        return 1
    for problem in result.problems:
        print(f'selfstab reindex: dropped: {problem}', file=sys.stderr)
    for f in result.rewritten:
        print(f'rewrote {f} (summary, indexes, statistics, footer)'
              + ('' if a.no_backup else f'; original kept as {f.name}.orig'))
    for f in result.untouched:
        print(f'{f} is complete; left as it is')
    if result.metadata_file is not None:
        print(f'wrote {result.metadata_file}')
    print(f'{result.messages} messages')
    return 0
