"""``selfstab train lander-transitions``: the command line of ``learning/lander_transitions``."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab train lander-transitions'


def parser() -> Parser:
    """The options of ``selfstab train lander-transitions``."""
    from selfstab_ros.learning import lander_transitions as lib
    from selfstab_ros.learning.lander_envs import ENV_KINDS
    p = Parser(PROG, lib.__doc__, paragraphs=1)
    p.add_argument('--envs', nargs='+', default=list(ENV_KINDS), metavar='ENV',
                   help=f'lander simulations, of {", ".join(ENV_KINDS)}')
    p.add_argument('--episodes', type=positive, default=200, help='episodes recorded per env')
    p.add_argument('--capacity', type=positive, default=20_000,
                   help='transitions kept per model (a seeded reservoir sample)')
    p.add_argument('--models-dir', type=Path,
                   help='where lander_<env>_safety.npz are read and written (default: the '
                   'shipped config/models)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Record and write the models; return the exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.learning import lander_transitions as lib
    args = parser().parse_args(argv)
    try:
        options = lib.Options(envs=tuple(args.envs), episodes=args.episodes,
                              capacity=args.capacity,
                              models_dir=args.models_dir or lib.shipped_models_dir())
        lib.run(options, echo=print)
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
