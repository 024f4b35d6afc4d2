"""``selfstab experiment pushes``: the command line of :mod:`selfstab_ros.experiments.pushes`."""
from __future__ import annotations

import argparse
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment; print one markdown row per metric weighting."""
    from selfstab_ros.experiments import pushes as experiment
    defaults = experiment.Options()
    parser = argparse.ArgumentParser(prog='selfstab experiment pushes',
                                     description=experiment.__doc__)
    parser.add_argument('--episodes', type=int, default=defaults.episodes)
    parser.add_argument('--record-episodes', type=int, default=defaults.record_episodes)
    parser.add_argument('--lam', type=float, default=defaults.lam,
                        help='lambda of Z: |x| <= lambda')
    parser.add_argument('--nu', type=int, default=defaults.nu, help='nudge period')
    parser.add_argument('--jump-factor', type=float, default=defaults.jump_factor)
    parser.add_argument('--gust-probability', type=float, default=defaults.gust_probability)
    args = parser.parse_args(argv)
    experiment.run(experiment.Options(
        episodes=args.episodes, record_episodes=args.record_episodes, lam=args.lam, nu=args.nu,
        jump_factor=args.jump_factor, gust_probability=args.gust_probability),
        echo=lambda line: print(line, flush=True))
    return 0
