"""The what-if over several logs, one after the other or fanned out on Dask, with totals.

Each log runs :func:`selfstab_ros.offline.whatif.run_what_if` (one per task); the reports
reduce to totals (:func:`totals`): states, overridden steps, interventions, recorded commands
and how many were reproduced, recoveries.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.offline.whatif import WhatIfConfig, WhatIfResult, run_what_if


def totals(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Return the totals over the logs' reports (``WhatIfResult.to_dict``)."""
    out = {'logs': len(reports), 'states': 0, 'overridden_steps': 0, 'interventions': 0,
           'recorded_commands': 0, 'recorded_commands_reproduced': 0, 'started': 0,
           'ended': 0, 'aborted': 0}
    for r in reports:
        for key in ('states', 'overridden_steps', 'interventions', 'recorded_commands',
                    'recorded_commands_reproduced'):
            out[key] += int(r[key])
        for key in ('started', 'ended', 'aborted'):
            out[key] += int(r['recoveries'][key])
    return out


def totals_text(t: dict[str, Any]) -> str:
    """The totals line of several logs."""
    cmds = (f'recorded commands reproduced: {t["recorded_commands_reproduced"]} of '
            f'{t["recorded_commands"]}; ' if t['recorded_commands'] else '')
    return (f'total over {t["logs"]} logs: {t["states"]} states; {cmds}overridden steps: '
            f'{t["overridden_steps"]} in {t["interventions"]} interventions; recoveries '
            f'{t["started"]} started, {t["ended"]} ended, {t["aborted"]} aborted')


def config_values(config: WhatIfConfig) -> dict[str, Any]:
    """The options as plain values (what travels to a Dask worker)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}


def whatif_many(logs: Sequence[str | os.PathLike[str]],
                model: str | os.PathLike[str] | None, config: WhatIfConfig, *,
                workers: int = 1, scheduler: str | None = None
                ) -> tuple[list[WhatIfResult] | None, dict[str, Any]]:
    """Run the what-if of every log; return the results (serial runs) and the summary.

    The summary is ``{'logs': [report per log], 'totals': {...}}``. With ``workers > 1`` or a
    ``scheduler`` the logs fan out on Dask and only the reports come back (results None).
    Raises ``SelfStabError`` or ``RecordingError``.
    """
    if workers > 1 or scheduler:
        from selfstab_ros.offline.fanout import dask_client, whatif_on
        loaded = SafetyModel.load(model) if model is not None else None
        with dask_client(workers, scheduler) as client:
            reports = whatif_on(client, logs, loaded, config_values(config))
        return None, {'logs': reports, 'totals': totals(reports)}
    results = [run_what_if(p, model, config) for p in logs]
    reports = [r.to_dict() for r in results]
    return results, {'logs': reports, 'totals': totals(reports)}


__all__ = ['config_values', 'totals', 'totals_text', 'whatif_many']
