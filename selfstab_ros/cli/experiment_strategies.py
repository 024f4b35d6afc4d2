"""``selfstab experiment strategies``: greedy vs field recovery (experiments/strategies.py)."""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, print the table, write CSV and PNG."""
    from selfstab_ros.experiments import strategies as experiment
    parser = argparse.ArgumentParser(prog='selfstab experiment strategies',
                                     description=experiment.__doc__)
    parser.add_argument('--mazes', type=int, default=20)
    parser.add_argument('--slip', type=float, nargs='+', default=[0.0, 0.05, 0.1])
    parser.add_argument('--braid', type=float, default=0.5,
                        help='probability of removing each wall of the spanning-tree maze')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', type=Path, default=Path('out/strategies'))
    parser.add_argument('--quick', action='store_true', help='3 mazes, no slip')
    args = parser.parse_args(argv)
    if args.quick:
        args.mazes, args.slip = 3, [0.0]
    if any(not 0 <= s <= 1 for s in args.slip):
        parser.error('--slip values must be in [0, 1]')
    done = experiment.run_experiment(args.mazes, args.slip, args.braid, args.seed, args.out)
    print(experiment.table(done.summary))
    print(f'{args.mazes} mazes, {len(done.rows)} recoveries in {done.seconds:.1f} s; '
          f'wrote {args.out}/')
    return 0
