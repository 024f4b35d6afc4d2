"""``selfstab experiment maze``: the command line of :mod:`selfstab_ros.experiments.maze`."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab experiment maze'


def parser() -> Parser:
    """The options of ``selfstab experiment maze``."""
    from selfstab_ros.core.stabilizer import StabilizerConfig
    from selfstab_ros.experiments import maze as experiment
    quick = experiment.QUICK_EPISODES
    p = Parser(PROG, experiment.__doc__)
    p.add_argument('--episodes', type=positive,
                   help=f'episodes per scenario (default: 5000; {quick} with --quick)')
    p.add_argument('--seed', type=int, default=0, help='seed of the episodes')
    p.add_argument('--layout', default='both', choices=('open', 'walls', 'both'),
                   help='the maze layouts run')
    p.add_argument('--out', type=Path, default=Path('out/maze'), help='output directory')
    p.add_argument('--models', type=Path,
                   help='directory of the trained artifacts (default: the shipped config/models)')
    p.add_argument('--quick', action='store_true',
                   help=f'{quick} episodes unless --episodes says otherwise')
    p.add_argument('--block-after', type=positive, default=StabilizerConfig.block_after,
                   help='field strategy: no-change nudges before an edge is blocked')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment from the command line; return the exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import maze as experiment
    from selfstab_ros.learning.train_maze import default_out
    args = parser().parse_args(argv)
    episodes = args.episodes or (experiment.QUICK_EPISODES if args.quick else 5000)
    layouts = ('open', 'walls') if args.layout == 'both' else (args.layout,)
    out = args.out
    try:
        if args.models is not None and not args.models.is_dir():
            return fail(PROG, f'{args.models}: no such directory')
        config = experiment.ExperimentConfig(episodes=episodes, seed=args.seed,
                                             layouts=layouts, models=args.models or default_out(),
                                             block_after=args.block_after)
        done = experiment.run_experiment(config, out, figures=not args.no_figures)
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    print(done.text)
    print(f'\nsimulation {done.seconds:.1f} s; wrote {out}/episodes.csv, perturbations.csv, '
          f'results.md, summary.json{"" if args.no_figures else ", maze_*.png"}')
    return 0
