"""``selfstab experiment diffdrive``: the command of :mod:`selfstab_ros.experiments.diffdrive`."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from selfstab_ros.commandline import Parser, fail, positive

PROG = 'selfstab experiment diffdrive'


def parser() -> Parser:
    """The options of ``selfstab experiment diffdrive``."""
    from selfstab_ros.experiments import diffdrive as experiment
    d = experiment.Options()
    p = Parser(PROG, experiment.__doc__, paragraphs=1)
    p.add_argument('--shoves', type=positive, default=d.shoves,
                   help='shove episodes per row (6 with --quick)')
    p.add_argument('--shove-seed', type=int, default=d.shove_seed,
                   help='episode i has seed shove-seed + i in every row')
    p.add_argument('--drive-steps', type=positive, default=d.drive_steps,
                   help='control steps of the drive the models learn (3000 with --quick)')
    p.add_argument('--drive-seed', type=int, default=d.drive_seed, help='seed of the drive')
    p.add_argument('--drive-shove-every', type=int, default=d.drive_shove_every,
                   help='shove the drive every this many steps; 0: never')
    p.add_argument('--check-samples', type=positive, default=d.check_samples,
                   help="the check's starts (60 with --quick)")
    p.add_argument('--check-seed', type=int, default=d.check_seed, help="the check's seed")
    p.add_argument('--out', type=Path, default=d.out, help='folder of the results')
    p.add_argument('--quick', action='store_true',
                   help='6 shoves, a 3000-step drive, 60 check starts')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment; print the table; return the exit code."""
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.experiments import diffdrive as experiment
    args = parser().parse_args(argv)
    try:
        options = experiment.Options(
            shoves=args.shoves, shove_seed=args.shove_seed, drive_steps=args.drive_steps,
            drive_seed=args.drive_seed, drive_shove_every=args.drive_shove_every,
            check_samples=args.check_samples, check_seed=args.check_seed, out=args.out)
        if args.quick:
            options = replace(experiment.quick(options), out=args.out)
        print(experiment.run(options)[0])
    except (SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    return 0
