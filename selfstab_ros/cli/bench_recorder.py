"""``selfstab bench recorder``: the command line of :mod:`selfstab_ros.benchmarks.recorder`."""
from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, Parser

PROG = 'selfstab bench recorder'
PARTS = ('write', 'ingest', 'steady', 'whatif')


def parser() -> Parser:
    """The options of ``selfstab bench recorder``."""
    from selfstab_ros.benchmarks import recorder as bench
    p = Parser(PROG, bench.__doc__, paragraphs=1)
    p.add_argument('--duration', type=float, default=60.0, help='seconds of the 1 kHz x 4 run')
    p.add_argument('--messages', type=int, default=200_000, help='messages for the write test')
    p.add_argument('--skip', nargs='+', default=[], choices=PARTS, metavar='PART',
                   help=f'parts to skip, of {", ".join(PARTS)} (default: none)')
    p.add_argument('--json', action='store_true',
                   help='print the results as JSON on stdout (the table goes to stderr)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the table (or JSON); exit 0 when the targets are met, else 1."""
    from selfstab_ros.benchmarks import recorder as bench
    a = parser().parse_args(argv)
    done = bench.run_benchmark(a.duration, a.messages, set(a.skip))
    verdict = 'targets met' if done.ok else 'TARGETS MISSED'
    if a.json:
        print('\n'.join([*done.lines, verdict]), file=sys.stderr)
        print(json.dumps(done.results, indent=1, default=str))
    else:
        print('\n'.join([*done.lines, verdict]))
    return 0 if done.ok else FAILED
