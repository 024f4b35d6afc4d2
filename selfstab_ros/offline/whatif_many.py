"""``selfstab whatif``: the offline what-if over many logs, fanned out on Dask, with totals.

    selfstab whatif LOG... --model MODEL [--params-file supervisor.yaml]
        [--state-topic odom] [--nominal-topic cmd_vel_policy] [--cmd-topic cmd_vel]
        [--workers N | --scheduler ADDRESS] [--json]

Each log runs :func:`selfstab_ros.offline.whatif.run_what_if` (one per task), and the
summaries reduce to totals: states, steps the supervisor would override, interventions,
recoveries. With the params file the what-if decides as the node does (its arbiter, adapters
and stabilizer from that file). Exit 0, or 2 for bad input.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from selfstab_ros.core.model import SafetyModel


def whatif_config(state_topic: str = 'state', nominal_topic: str = 'nominal_cmd',
                  cmd_topic: str = 'cmd', params_file: str | None = None,
                  state_fields: Sequence[str] | None = None) -> dict[str, Any]:
    """Return the what-if options (plain values, as sent to workers).

    With a params file the what-if runs the node's own setup from it (arbiter, adapters,
    stabilizer); its problems are reported first, one line each, as the node would meet them.
    """
    config: dict[str, Any] = {'state_topic': state_topic, 'nominal_topic': nominal_topic,
                              'cmd_topic': cmd_topic}
    if params_file:
        from selfstab_ros.paramsfile import read_params, supervisor_kinds
        read_params(params_file, 'supervisor', supervisor_kinds())
        config['params_file'] = str(params_file)
    if state_fields:
        config['state_fields'] = list(state_fields)
    return config


def whatif_many(logs: Sequence[str], model_path: str, config: dict[str, Any], *,
                workers: int = 1, scheduler: str | None = None) -> dict[str, Any]:
    """Run the what-if of every log (on Dask with ``workers > 1`` or a ``scheduler``).

    Returns ``{'logs': [summary per log], 'totals': {...}}``; raises ``SelfStabError``.
    """
    from selfstab_ros.offline.fanout import (
        dask_client,
        model_to_bytes,
        reduce_whatif,
        whatif_on,
        whatif_one,
    )
    model = SafetyModel.load(model_path)
    if workers > 1 or scheduler:
        with dask_client(workers, scheduler) as client:
            return dict(whatif_on(client, logs, model, config))
    data = model_to_bytes(model)
    return dict(reduce_whatif([whatif_one(str(p), data, config) for p in logs]))


def summary_text(result: dict[str, Any]) -> str:
    """Return the per-log lines and the totals line ``selfstab whatif`` prints."""
    lines = []
    for r in result['logs']:
        rec = r['recoveries']
        lines.append(f"{r['file']}: {r['states']} states, would override "
                     f"{r['would_override_steps']} steps in {r['interventions']} interventions; "
                     f"recoveries {rec['started']} started, {rec['ended']} ended, "
                     f"{rec['aborted']} aborted")
    t = result['totals']
    lines.append(f"total over {t['logs']} logs: {t['states']} states, would override "
                 f"{t['would_override_steps']} steps in {t['interventions']} interventions; "
                 f"recoveries {t['started']} started, {t['ended']} ended, {t['aborted']} aborted")
    return '\n'.join(lines)
