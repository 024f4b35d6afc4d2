"""``selfstab learn``: the command line of :mod:`selfstab_ros.tools.learn`."""
from __future__ import annotations

import json
from collections.abc import Sequence

from selfstab_ros.cli.offline_options import add_setup_options
from selfstab_ros.commandline import FAILED, OK, USAGE, Parser, fail

DESCRIPTION = """\
Learn Omega and Psi from recorded logs, exactly as the supervisor learns online.

  selfstab learn LOG... -o model.npz            as the log's supervisor ran (its recorded config)
  selfstab learn drive.mcap -o model.npz --params-file supervisor.yaml --spec spec.yaml

Each log's states and commands are given, in the order they reached the node, to the
supervisor's own arbiter with learning on: the parameters of the params files given, else of
the supervisor config recorded in the log, then the -p overrides (its adapters, timeouts and
trigger decide what is learned). The model learned into is --model, an empty one of --spec, or
the parameters' model_path (the model the recorded supervisor loaded). Supervision is off while
learning (the recorded command is what the robot executed) unless --as-deployed. With --workers
or --scheduler the logs fan out on Dask and the partial models merge, in log order, into the
model the serial run gives.

Exit 0 when something was learned, 1 when nothing was or a log is damaged (refused unless
--allow-damaged), 2 for a usage or input error.
"""


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``selfstab learn``; exit 0 when something was learned, 1 when not, 2 on bad input."""
    prog = 'selfstab learn'
    parser = Parser(prog, DESCRIPTION)
    parser.add_argument('logs', nargs='+', metavar='LOG',
                        help='logs: .mcap files or rosbag2 bag folders')
    parser.add_argument('-o', '--output', required=True, help='model file to write (.npz)')
    parser.add_argument('--model', help="model to learn into (default: the parameters' "
                        'model_path)')
    parser.add_argument('--spec', help='learn into an empty model of this spec (default: none; '
                        'the model of --model or the parameters)')
    add_setup_options(parser)
    parser.add_argument('--as-deployed', action='store_true',
                        help="keep the parameters' enabled (supervision on while learning); "
                             'default: off, the recorded command passes through')
    parser.add_argument('--workers', type=int, default=1,
                        help='fan out over this many local Dask worker processes')
    parser.add_argument('--scheduler', help='address of an existing Dask scheduler (default: '
                        'none; --workers local processes)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    args = parser.parse_args(argv)
    from pathlib import Path
    missing = next((log for log in args.logs if not Path(log).exists()), None)
    if missing is not None:
        return fail(prog, f'{missing}: no such log (an .mcap file or a rosbag2 bag folder)')
    from dataclasses import asdict

    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.offline.feed import DamagedLogError
    from selfstab_ros.offline.from_logs import LearnConfig
    from selfstab_ros.recording.errors import RecordingError
    from selfstab_ros.tools import learn as tool
    config = LearnConfig(args.state_topic, args.nominal_topic, args.node_name,
                         args.as_deployed, tuple(args.overrides), args.allow_damaged,
                         tuple(args.params_file))
    try:
        result = tool.learn(args.logs, None, args.output, model=args.model, spec=args.spec,
                            config=config, workers=args.workers, scheduler=args.scheduler,
                            progress=not args.no_progress and not args.json)
    except DamagedLogError as exc:
        return fail(prog, exc, FAILED)
    except (SelfStabError, RecordingError, OSError) as exc:
        return fail(prog, exc, USAGE)
    model = result.model
    if args.json:
        print(json.dumps({**asdict(result.report), 'output': str(result.path),
                          'model_from': result.model_from, 'pushes_left_out': result.pushes,
                          'transitions': int(model.omega.transitions.sum()),
                          'psi': len(model.visited)}, indent=1))
    else:
        print(result.report.to_text() + '\n' + result.to_text()
              + f'\n  learned into: {result.model_from}\n'
              f'wrote {result.path}: {int(model.omega.transitions.sum())} transitions in '
              f'Omega, |Psi| {len(model.visited)} ({len(model.safe_visited())} safe)')
    return OK if result.report.learned else FAILED
