"""``selfstab experiment holonomic``: the command of :mod:`selfstab_ros.experiments.holonomic`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison; print the table; return the exit code."""
    from selfstab_ros.experiments import holonomic as experiment
    defaults = experiment.Options()
    p = argparse.ArgumentParser(prog='selfstab experiment holonomic',
                                description=(experiment.__doc__ or '').split('\n\n')[0])
    p.add_argument('--episodes', type=int, default=defaults.episodes)
    p.add_argument('--seed', type=int, default=defaults.seed)
    p.add_argument('--record-episodes', type=int, default=defaults.record_episodes)
    p.add_argument('--shove-probability', type=float, default=defaults.shove_probability)
    p.add_argument('--out', type=Path, default=defaults.out)
    p.add_argument('--quick', action='store_true', help='10 episodes, 20 recorded')
    args = p.parse_args(list(argv) if argv is not None else None)
    try:
        options = experiment.Options(
            episodes=10 if args.quick else args.episodes, seed=args.seed,
            record_episodes=20 if args.quick else args.record_episodes,
            shove_probability=args.shove_probability, out=args.out)
        print(experiment.run(options))
    except (SelfStabError, OSError) as exc:
        print(f'selfstab experiment holonomic: {exc}', file=sys.stderr)
        return 2
    return 0
