"""``selfstab train lander``: the command line of :mod:`selfstab_ros.learning.train_lander`."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Run the trainer (or, with ``--evaluate``, only score a saved policy); return the code."""
    from selfstab_ros.learning import train_lander as lib
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    parser = argparse.ArgumentParser(prog='selfstab train lander', description=lib.__doc__)
    parser.add_argument('--env', choices=ENV_KINDS, default='gym')
    parser.add_argument('--seed', type=int, default=None, help='overrides the YAML seed')
    parser.add_argument('--out', type=Path, default=Path('out/lander'))
    parser.add_argument('--config', type=Path, default=None)
    parser.add_argument('--quick', action='store_true', help='a few thousand steps (tests)')
    parser.add_argument('--total-steps', type=int, default=None)
    parser.add_argument('--no-progress', action='store_true')
    parser.add_argument('--evaluate', type=Path, default=None, metavar='POLICY.npz',
                        help='only evaluate a saved policy (and the heuristic), no training')
    parser.add_argument('--eval-episodes', type=int, default=100)
    parser.add_argument('--eval-seed', type=int, default=10000)
    args = parser.parse_args(list(argv) if argv is not None else None)
    try:
        if args.evaluate is not None:
            text = json.dumps(lib.evaluate_saved(args.evaluate, args.env, args.eval_seed,
                                                 args.eval_episodes), indent=2)
        else:
            text = lib.run(lib.Options(
                env=args.env, seed=args.seed, out=args.out, config=args.config,
                quick=args.quick, total_steps=args.total_steps,
                progress=not args.no_progress)).to_text()
    except (SelfStabError, OSError) as exc:
        print(f'selfstab train lander: {exc}', file=sys.stderr)
        return 2
    print(text)
    return 0
