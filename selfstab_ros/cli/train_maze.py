"""``selfstab train maze``: the command line of :mod:`selfstab_ros.learning.train_maze`."""
from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Train one or both layouts and write their artifacts; return the exit code."""
    from selfstab_ros.learning import train_maze as tool
    parser = argparse.ArgumentParser(prog='selfstab train maze', description=tool.__doc__)
    parser.add_argument('--layout', default='both',
                        help='open, walls, both, or a layout file path (default both)')
    parser.add_argument('--config', default=None,
                        help='hyperparameter YAML (default: config/maze_training.yaml)')
    parser.add_argument('--out', default=None,
                        help='output directory (default: the shipped config/models)')
    parser.add_argument('--seed', type=int, default=None, help='override the config seed')
    parser.add_argument('--episodes', type=int, default=None, help='override the episodes')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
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
    except SelfStabError as exc:
        print(f'selfstab train maze: {exc}', file=sys.stderr)
        return 2
    return 0
