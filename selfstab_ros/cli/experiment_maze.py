"""``selfstab experiment maze``: the command line of :mod:`selfstab_ros.experiments.maze`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment from the command line; return the exit code."""
    from selfstab_ros.core.stabilizer import StabilizerConfig
    from selfstab_ros.experiments import maze as experiment
    from selfstab_ros.learning.train_maze import default_out
    quick = experiment.QUICK_EPISODES
    parser = argparse.ArgumentParser(prog='selfstab experiment maze',
                                     description=experiment.__doc__)
    parser.add_argument('--episodes', type=int, default=None,
                        help=f'episodes per scenario (default 5000; {quick} with --quick)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--layout', default='both', help='open, walls or both (default both)')
    parser.add_argument('--out', default='out/maze', help='output directory (default out/maze)')
    parser.add_argument('--models', default=None,
                        help='directory of the trained artifacts (default config/models)')
    parser.add_argument('--quick', action='store_true',
                        help=f'{quick} episodes unless --episodes says otherwise')
    parser.add_argument('--block-after', type=int, default=StabilizerConfig.block_after,
                        help='field strategy: no-change nudges before an edge is blocked '
                             '(default: the core default, %(default)s)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    episodes = args.episodes if args.episodes is not None else (quick if args.quick else 5000)
    if episodes < 1:
        parser.error('--episodes must be >= 1')
    layouts = ('open', 'walls') if args.layout == 'both' else (args.layout,)
    out = Path(args.out)
    try:
        models = Path(args.models) if args.models else default_out()
        config = experiment.ExperimentConfig(episodes=episodes, seed=args.seed,
                                             layouts=layouts, models=models,
                                             block_after=args.block_after)
        done = experiment.run_experiment(config, out, figures=not args.no_figures)
    except SelfStabError as exc:
        print(f'selfstab experiment maze: {exc}', file=sys.stderr)
        return 2
    print(done.text)
    print(f'\nsimulation {done.seconds:.1f} s; wrote {out}/episodes.csv, perturbations.csv, '
          f'results.md, summary.json{"" if args.no_figures else ", maze_*.png"}')
    return 0
