"""``selfstab train lander-transitions``: the command line of ``learning/lander_transitions``."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Record and write the models; return the exit code."""
    from selfstab_ros.learning import lander_transitions as lib
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    p = argparse.ArgumentParser(prog='selfstab train lander-transitions',
                                description=(lib.__doc__ or '').split('\n\n')[0])
    p.add_argument('--envs', default=','.join(ENV_KINDS))
    p.add_argument('--episodes', type=int, default=200)
    p.add_argument('--capacity', type=int, default=20_000,
                   help='transitions kept per model (a seeded reservoir sample)')
    p.add_argument('--models-dir', type=Path, default=None,
                   help='where lander_<env>_safety.npz are read and written (default: the '
                   'shipped config/models)')
    args = p.parse_args(list(argv) if argv is not None else None)
    try:
        options = lib.Options(envs=tuple(args.envs.split(',')), episodes=args.episodes,
                              capacity=args.capacity, models_dir=args.models_dir
                              or lib.shipped_models_dir())
        lib.run(options, echo=print)
    except (SelfStabError, OSError) as exc:
        print(f'selfstab train lander-transitions: {exc}', file=sys.stderr)
        return 2
    return 0
