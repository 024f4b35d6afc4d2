"""``selfstab whatif``: the command line of :mod:`selfstab_ros.offline.whatif_many`."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from selfstab_ros.core.errors import SelfStabError


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``selfstab whatif``; exit 0, or 2 with one line for bad input."""
    from selfstab_ros.offline import whatif_many as tool
    parser = argparse.ArgumentParser(prog='selfstab whatif', description=tool.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('logs', nargs='+')
    parser.add_argument('--model', required=True, help='SafetyModel file (.npz)')
    parser.add_argument('--params-file', help="the supervisor's params file")
    parser.add_argument('--state-topic', default='state')
    parser.add_argument('--nominal-topic', default='nominal_cmd')
    parser.add_argument('--cmd-topic', default='cmd')
    parser.add_argument('--state-fields', nargs='+', help='dotted field paths of the state')
    parser.add_argument('--workers', type=int, default=1)
    parser.add_argument('--scheduler', help='address of an existing Dask scheduler')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    args = parser.parse_args(argv)
    try:
        config = tool.whatif_config(args.state_topic, args.nominal_topic, args.cmd_topic,
                                    args.params_file, args.state_fields)
        result = tool.whatif_many(args.logs, args.model, config, workers=args.workers,
                                  scheduler=args.scheduler)
    except SelfStabError as exc:
        print(f'selfstab whatif: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2, default=str) if args.json else tool.summary_text(result))
    return 0
