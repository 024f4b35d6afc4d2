"""``selfstab bench supervisor``: the command line of the supervisor latency benchmark.

The work is in :mod:`selfstab_ros.benchmarks.supervisor_latency`.
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the table (and write JSON with ``--json``)."""
    from selfstab_ros.benchmarks import supervisor_latency as bench
    parser = argparse.ArgumentParser(prog='selfstab bench supervisor', description=bench.__doc__)
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0])
    parser.add_argument('--seconds', type=float, default=2.0,
                        help='measured seconds per run (at least 300 states)')
    parser.add_argument('--rounds', type=int, default=2,
                        help='runs per node, alternating relay and supervisor')
    parser.add_argument('--placements', nargs='+', default=list(bench.PLACEMENTS),
                        choices=list(bench.PLACEMENTS),
                        help='same: one executor in this process; cross: the node in a child '
                        'process; parallel: relay and supervisors in child processes at once')
    parser.add_argument('--scenarios', nargs='+', default=['safe', 'recovering'],
                        choices=sorted(bench.SCENARIOS))
    parser.add_argument('--executors', nargs='+', default=list(bench.EXECUTORS),
                        choices=list(bench.EXECUTORS),
                        help='executor of every node in a pass (relay, supervisor, probe)')
    parser.add_argument('--json', type=Path, help='also write the results here')
    parser.add_argument('--no-handler', dest='handler', action='store_false',
                        help='skip the callback-cost table')
    args = parser.parse_args(argv)
    options = bench.Options(tuple(args.rates), args.seconds, args.rounds,
                            tuple(args.placements), tuple(args.scenarios),
                            tuple(args.executors), args.handler)
    report = bench.run(options, echo=lambda line: print(line, flush=True))
    print(report.to_text())
    if args.json:
        args.json.write_text(report.to_json())
    return 0
