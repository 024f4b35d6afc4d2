"""``selfstab experiment holonomic``: the command of :mod:`selfstab_ros.experiments.holonomic`."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.commandline import Parser, fail

PROG = 'selfstab experiment holonomic'


def parser() -> Parser:
    """The options of ``selfstab experiment holonomic``."""
    from selfstab_ros.experiments import holonomic as experiment
    defaults = experiment.Options()
    p = Parser(PROG, experiment.__doc__, paragraphs=1)
    p.add_argument('--episodes', type=int, default=defaults.episodes,
                   help='episodes per strategy (10 with --quick)')
    p.add_argument('--seed', type=int, default=defaults.seed, help='first episode seed')
    p.add_argument('--record-episodes', type=int, default=defaults.record_episodes,
                   help="episodes recorded for the planner's store (20 with --quick)")
    p.add_argument('--shove-probability', type=float, default=defaults.shove_probability,
                   help='probability of a shove per step')
    p.add_argument('--out', type=Path, default=defaults.out, help='folder of the results')
    p.add_argument('--quick', action='store_true', help='10 episodes, 20 recorded')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison; print the table; return the exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import holonomic as experiment
    args = parser().parse_args(argv)
    try:
        options = experiment.Options(
            episodes=10 if args.quick else args.episodes, seed=args.seed,
            record_episodes=20 if args.quick else args.record_episodes,
            shove_probability=args.shove_probability, out=args.out)
        print(experiment.run(options))
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
