"""``selfstab bench recorder``: the command line of :mod:`selfstab_ros.benchmarks.recorder`."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a table (and JSON with ``--json``); return 0 if targets met."""
    from selfstab_ros.benchmarks import recorder as bench
    p = argparse.ArgumentParser(prog='selfstab bench recorder',
                                description=bench.__doc__.split('\n')[0])
    p.add_argument('--duration', type=float, default=60.0, help='seconds of the 1 kHz x 4 run')
    p.add_argument('--messages', type=int, default=200_000, help='messages for the write test')
    p.add_argument('--skip', default='', help='comma list of parts to skip: write,ingest,'
                   'steady,whatif')
    p.add_argument('--json', action='store_true', help='also print the results as JSON')
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    skip = {s.strip() for s in a.skip.split(',') if s.strip()}
    done = bench.run_benchmark(a.duration, a.messages, skip)
    print('\n'.join(done.lines))
    if a.json:
        print(json.dumps(done.results, indent=1, default=str))
    print('targets met' if done.ok else 'TARGETS MISSED')
    return 0 if done.ok else 1
