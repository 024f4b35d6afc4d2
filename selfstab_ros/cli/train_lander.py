"""``selfstab train lander``: the command line of :mod:`selfstab_ros.learning.train_lander`."""
from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab train lander'


def parser() -> Parser:
    """The options of ``selfstab train lander``."""
    from selfstab_ros.learning import train_lander as lib
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    p = Parser(PROG, lib.__doc__)
    p.add_argument('--env', choices=ENV_KINDS, default='gym', help='the lander simulation')
    p.add_argument('--seed', type=int, help="override the YAML's seed (default: the YAML's)")
    p.add_argument('--out', type=Path, default=Path('out/lander'),
                   help='folder of the trained policy and its report')
    p.add_argument('--config', type=Path,
                   help='training YAML (default: config/lander_training.yaml)')
    p.add_argument('--quick', action='store_true', help='a few thousand steps (tests)')
    p.add_argument('--total-steps', type=positive,
                   help="override the YAML's training steps (default: the YAML's)")
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--evaluate', type=Path, metavar='POLICY.npz',
                   help='only evaluate a saved policy (and the heuristic), no training '
                   '(default: train)')
    p.add_argument('--eval-episodes', type=positive, default=100,
                   help='episodes of the evaluation')
    p.add_argument('--eval-seed', type=int, default=10000,
                   help='first seed of the evaluation episodes')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the trainer (or, with ``--evaluate``, only score a saved policy); return the code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.learning import train_lander as lib
    args = parser().parse_args(argv)
    try:
        if args.evaluate is not None:
            if not args.evaluate.is_file():
                return fail(PROG, f'{args.evaluate}: no such file')
            text = json.dumps(lib.evaluate_saved(args.evaluate, args.env, args.eval_seed,
                                                 args.eval_episodes), indent=2)
        else:
            text = lib.run(lib.Options(
                env=args.env, seed=args.seed, out=args.out, config=args.config,
                quick=args.quick, total_steps=args.total_steps,
                progress=not args.no_progress)).to_text()
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    print(text)
    return 0
