"""``selfstab whatif``: the command line of :mod:`selfstab_ros.offline.whatif`."""
from __future__ import annotations

import json
from collections.abc import Sequence

from selfstab_ros.cli.offline_options import add_setup_options
from selfstab_ros.commandline import FAILED, OK, USAGE, Parser, fail, seconds

DESCRIPTION = """\
What the supervisor did or would do over recorded logs, and why.

  selfstab whatif LOG...                        as the log's supervisor ran (its recorded config)
  selfstab whatif LOG --params-file P -p strategy:=field    what another setup would do

Every recorded state and nominal is given, in the order they reached the node, to the
supervisor's own arbiter, built from the supervisor config recorded in the log (the ~/config
topic, recorded by default) or from the params files given, then the -p overrides. The report
says where the parameters and the model came from, 'recorded commands reproduced: K of N' when
the log holds the supervisor's cmd (each one not reproduced listed with the arbiter's kind and
reason), the overridden steps counted per reason with the first time each occurred, and the
recoveries. A LOG is a .mcap file (with its split files), a rosbag2 bag folder, or its
metadata.yaml, written by this package's recorder, ros2 bag, rosbags or mcap_ros2.

Exit 0 after the report; 1 when a log is damaged (refused unless --allow-damaged); 2 for a
usage or input error (a missing file, a bad params file or override, no state topic).
"""


def parser(prog: str = 'selfstab whatif') -> Parser:
    """Return the command's parser (``selfstab replay LOG --what-if`` uses it too)."""
    p = Parser(prog, DESCRIPTION)
    p.add_argument('logs', nargs='+', metavar='LOG', help='the logs to analyse')
    p.add_argument('--model', help="SafetyModel file (.npz); default: the parameters' "
                   'model_path, the one the recorded supervisor loaded')
    add_setup_options(p)
    p.add_argument('--cmd-topic', help="recorded supervisor command to reproduce (default: as "
                   "recorded, else 'cmd')")
    p.add_argument('--events-topic', help='recorded supervisor events (default: as recorded, '
                   "else 'supervisor_events')")
    p.add_argument('--order-window', type=seconds, default=0.01, metavar='S',
                   help='seconds within which the log cannot tell the order of two inputs, or '
                   'of an input and the cmd it answered; both orders are tried there')
    p.add_argument('--png', metavar='FILE', help='write the timeline of the (first) log here '
                   '(default: no figure)')
    p.add_argument('--json', action='store_true', help='print the reports as JSON')
    p.add_argument('--workers', type=int, default=1,
                   help='fan the logs out over this many local Dask worker processes')
    p.add_argument('--scheduler', help='address of an existing Dask scheduler (default: none; '
                   '--workers local processes)')
    return p


def main(argv: Sequence[str] | None = None, prog: str = 'selfstab whatif') -> int:
    """Run ``selfstab whatif``; exit 0, 1 for a damaged log, 2 for bad input."""
    args = parser(prog).parse_args(argv)
    from selfstab_ros.core.errors import SelfStabError
    from selfstab_ros.offline.feed import DamagedLogError
    from selfstab_ros.offline.whatif import WhatIfConfig, write_timeline
    from selfstab_ros.offline.whatif_many import totals_text, whatif_many
    from selfstab_ros.recording.errors import RecordingError

    config = WhatIfConfig(
        state_topic=args.state_topic, nominal_topic=args.nominal_topic,
        cmd_topic=args.cmd_topic, events_topic=args.events_topic,
        params_files=tuple(args.params_file), overrides=tuple(args.overrides),
        node_name=args.node_name, order_window=args.order_window,
        allow_damaged=args.allow_damaged)
    try:
        results, summary = whatif_many(args.logs, args.model, config, workers=args.workers,
                                       scheduler=args.scheduler)
        if args.png and results:
            write_timeline(results[0], args.png)
    except DamagedLogError as exc:
        return fail(prog, exc, FAILED)
    except (SelfStabError, RecordingError, OSError) as exc:
        return fail(prog, exc, USAGE)
    if args.json:
        print(json.dumps(summary, indent=1, default=str))
        return OK
    texts = ([r.to_text() for r in results] if results is not None
             else [_summary_text(r) for r in summary['logs']])
    if len(summary['logs']) > 1:
        texts.append(totals_text(summary['totals']))
    print('\n'.join(texts))
    return OK


def _summary_text(report: dict) -> str:  # type: ignore[type-arg]
    """One log's line from its report (a Dask worker sends the report, not the result)."""
    cmds = (f'recorded commands reproduced: {report["recorded_commands_reproduced"]} of '
            f'{report["recorded_commands"]}; ' if report['recorded_commands'] else '')
    return (f'{report["file"]}: {report["states"]} states; {cmds}overridden steps: '
            f'{report["overridden_steps"]} in {report["interventions"]} interventions')
