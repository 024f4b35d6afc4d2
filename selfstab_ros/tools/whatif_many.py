"""``selfstab whatif``: the offline what-if over many logs, fanned out on Dask, with totals.

    selfstab whatif LOG... --model MODEL [--params-file supervisor.yaml]
        [--state-topic odom] [--nominal-topic cmd_vel_policy] [--cmd-topic cmd_vel]
        [--workers N | --scheduler ADDRESS] [--json]

Each log runs :func:`selfstab_ros.recording.whatif.run_what_if` (one per task), and the
summaries reduce to totals: states, steps the supervisor would override, interventions,
recoveries. With the params file the what-if decides as the node does (its arbiter, adapters
and stabilizer from that file). Exit 0, or 2 for bad input.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel


def whatif_config(args: Any) -> dict[str, Any]:
    """Return the what-if options (plain values, as sent to workers) of the arguments.

    With a params file the what-if runs the node's own setup from it (arbiter, adapters,
    stabilizer); its problems are reported first, one line each, as the node would meet them.
    """
    config: dict[str, Any] = {'state_topic': args.state_topic,
                              'nominal_topic': args.nominal_topic, 'cmd_topic': args.cmd_topic}
    if args.params_file:
        from selfstab_ros.tools.paramsfile import read_params, supervisor_kinds
        read_params(args.params_file, 'supervisor', supervisor_kinds())
        config['params_file'] = str(args.params_file)
    if args.state_fields:
        config['state_fields'] = list(args.state_fields)
    return config


def main(argv: Sequence[str] | None = None) -> int:
    """Run the what-if over the logs and print the totals (and each log's line)."""
    parser = argparse.ArgumentParser(prog='selfstab whatif', description=__doc__,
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
        from selfstab_ros.distributed.fanout import (
            dask_client,
            model_to_bytes,
            reduce_whatif,
            whatif_on,
            whatif_one,
        )
        model = SafetyModel.load(args.model)
        config = whatif_config(args)
        if args.workers > 1 or args.scheduler:
            with dask_client(args.workers, args.scheduler) as client:
                result = whatif_on(client, args.logs, model, config)
        else:
            data = model_to_bytes(model)
            result = reduce_whatif([whatif_one(str(p), data, config) for p in args.logs])
    except SelfStabError as exc:
        print(f'selfstab whatif: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2, default=str))
        return 0
    for r in result['logs']:
        rec = r['recoveries']
        print(f"{r['file']}: {r['states']} states, would override {r['would_override_steps']} "
              f"steps in {r['interventions']} interventions; recoveries {rec['started']} "
              f"started, {rec['ended']} ended, {rec['aborted']} aborted")
    t = result['totals']
    print(f"total over {t['logs']} logs: {t['states']} states, would override "
          f"{t['would_override_steps']} steps in {t['interventions']} interventions; "
          f"recoveries {t['started']} started, {t['ended']} ended, {t['aborted']} aborted")
    return 0


if __name__ == '__main__':
    sys.exit(main())
