"""``selfstab experiment pushes``: the command line of :mod:`selfstab_ros.experiments.pushes`."""
from __future__ import annotations

from collections.abc import Sequence

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab experiment pushes'


def parser() -> Parser:
    """The options of ``selfstab experiment pushes``."""
    from selfstab_ros.experiments import pushes as experiment
    defaults = experiment.Options()
    p = Parser(PROG, experiment.__doc__)
    p.add_argument('--episodes', type=positive, default=defaults.episodes,
                   help='episodes per metric weighting')
    p.add_argument('--record-episodes', type=positive, default=defaults.record_episodes,
                   help='episodes recorded into the model first')
    p.add_argument('--lam', type=float, default=defaults.lam, help='lambda of Z: |x| <= lambda')
    p.add_argument('--nu', type=positive, default=defaults.nu, help='nudge period')
    p.add_argument('--jump-factor', type=float, default=defaults.jump_factor,
                   help="the stabilizer's jump_factor: a state change this many times the "
                   'expected one is a push')
    p.add_argument('--gust-probability', type=float, default=defaults.gust_probability,
                   help='gust probability per step')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment; print one markdown row per metric weighting."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import pushes as experiment
    args = parser().parse_args(argv)
    try:
        experiment.run(experiment.Options(
            episodes=args.episodes, record_episodes=args.record_episodes, lam=args.lam,
            nu=args.nu, jump_factor=args.jump_factor, gust_probability=args.gust_probability),
            echo=lambda line: print(line, flush=True))
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
