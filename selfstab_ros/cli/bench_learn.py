"""``selfstab bench learn``: the command line of :mod:`selfstab_ros.benchmarks.learn_fanout`."""
from __future__ import annotations

import argparse
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; exit 1 if a fan-out run did not give the serial model."""
    from selfstab_ros.benchmarks import learn_fanout as bench
    parser = argparse.ArgumentParser(prog='selfstab bench learn', description=bench.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--logs', type=int, default=24, help='number of logs (default 24)')
    parser.add_argument('--steps', type=int, default=3000, help='control steps per log')
    parser.add_argument('--workers', type=int, nargs='+', default=[1, 2])
    parser.add_argument('--spec', default=bench.SPEC)
    parser.add_argument('--params-file', default=bench.PARAMS)
    args = parser.parse_args(argv)
    same = bench.run_benchmark(args.logs, args.steps, args.workers, spec=args.spec,
                               params_file=args.params_file)
    return 0 if same else 1
