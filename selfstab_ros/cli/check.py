"""``selfstab check``: report the legitimate unsafe states a model cannot recover from (eq. 3)."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; exit 0 when the condition holds, 1 when it fails, 2 on bad input.

    A continuous model goes to ``selfstab check continuous`` (sampled) with its defaults.
    """
    parser = argparse.ArgumentParser(prog='selfstab check', description=__doc__)
    parser.add_argument('model', help='SafetyModel file (.npz)')
    parser.add_argument('--layout', help='maze layout (name like "walls" or a file) whose walls '
                                         'are known in advance; without it no walls are assumed')
    parser.epilog = ('A continuous model is checked by sampling (selfstab check continuous); '
                     'its options (--params-file, --samples, ...) pass through.')
    args, extra = parser.parse_known_args(argv)
    try:
        model = SafetyModel.load(args.model)
        if model.changes.to_dict().get('type') != 'grid':
            # Continuous (sign-class) models: the sampled check, same exit codes.
            from selfstab_ros.cli.check_continuous import main as check_continuous
            return check_continuous([args.model, *extra])
        if extra:
            parser.error(f'unrecognized arguments for a grid model: {" ".join(extra)}')
        from selfstab_ros.tools.check import check_grid_model
        report = check_grid_model(model, args.layout)
    except (SelfStabError, OSError) as exc:
        # One line, whatever the file held: the message names the file and the problem.
        print('selfstab check: ' + ' '.join(str(exc).split()), file=sys.stderr)
        return 2
    print(report.to_text())
    return 0 if report.holds else 1
