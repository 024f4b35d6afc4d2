"""``selfstab learn``: the command line of :mod:`selfstab_ros.tools.learn`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``selfstab learn``; exit 0 when something was learned, 1 when not, 2 on bad input."""
    from selfstab_ros.offline.from_logs import LearnConfig
    from selfstab_ros.tools import learn as tool
    parser = argparse.ArgumentParser(prog='selfstab learn', description=tool.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('logs', nargs='+', help='logs: .mcap files or rosbag2 bag folders')
    parser.add_argument('--params-file', required=True, help="the supervisor's params file")
    parser.add_argument('-o', '--output', required=True, help='model file to write (.npz)')
    parser.add_argument('--model', help='model to learn into (default: model_path)')
    parser.add_argument('--spec', help='learn into an empty model of this spec')
    parser.add_argument('--state-topic', default='state',
                        help='recorded state topic (default state; e.g. odom)')
    parser.add_argument('--nominal-topic', default='nominal_cmd',
                        help='recorded command the robot executed (default nominal_cmd; e.g. '
                             'cmd_vel, or cmd when a supervisor drove)')
    parser.add_argument('--node-name', default='supervisor',
                        help='params file section (besides /**) to read')
    parser.add_argument('--as-deployed', action='store_true',
                        help="keep the params file's enabled (supervision on while learning); "
                             'default: off, the recorded command passes through')
    parser.add_argument('--workers', type=int, default=1,
                        help='fan out over this many local Dask worker processes')
    parser.add_argument('--scheduler', help='address of an existing Dask scheduler')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    config = LearnConfig(args.state_topic, args.nominal_topic, args.node_name, args.as_deployed)
    try:
        result = tool.learn(args.logs, args.params_file, args.output, model=args.model,
                            spec=args.spec, config=config, workers=args.workers,
                            scheduler=args.scheduler, progress=not args.no_progress)
    except (SelfStabError, OSError) as exc:
        print(f'selfstab learn: {exc}', file=sys.stderr)
        return 2
    model = result.model
    print(result.report.to_text())
    print(result.to_text())
    print(f'wrote {result.path}: {int(model.omega.transitions.sum())} transitions in Omega, '
          f'|Psi| {len(model.visited)} ({len(model.safe_visited())} safe)')
    return 0 if result.report.learned else 1
