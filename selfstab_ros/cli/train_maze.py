"""``selfstab train maze``: the command line of :mod:`selfstab_ros.learning.train_maze`."""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab train maze'


def parser() -> Parser:
    """The options of ``selfstab train maze``."""
    from selfstab_ros.learning import train_maze as tool
    p = Parser(PROG, tool.__doc__)
    p.add_argument('--layout', default='both',
                   help='open, walls, both, or a layout file path')
    p.add_argument('--config', help='hyperparameter YAML (default: config/maze_training.yaml)')
    p.add_argument('--out', help='output directory (default: the shipped config/models)')
    p.add_argument('--seed', type=int, help="override the config's seed (default: the "
                   "config's)")
    p.add_argument('--episodes', type=positive,
                   help="override the config's episodes (default: the config's)")
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Train one or both layouts and write their artifacts; return the exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.learning import train_maze as tool
    args = parser().parse_args(argv)
    try:
        config = tool.load_config(args.config or tool.default_config())
        out = args.out or tool.default_out()
        overrides = {k: v for k, v in (('seed', args.seed), ('episodes', args.episodes))
                     if v is not None}
        if overrides:
            config = dataclasses.replace(config, **overrides)
        for name in ['open', 'walls'] if args.layout == 'both' else [args.layout]:
            done = tool.train_layout(name, config, out, progress=not args.no_progress)
            print(tool.summary(done.result))
            print(f'wrote {done.qtable_path} and {done.model_path}\n')
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
