"""What the supervisor reports, pure: its status line and the key values of /diagnostics.

The node wraps these in ``diagnostic_msgs`` (:meth:`SupervisorNode.status`,
``/diagnostics``); the levels are diagnostic_msgs' (OK 0, WARN 1, ERROR 2) as plain ints, so
nothing here imports ROS.
"""
from __future__ import annotations

import json
from typing import Any

from selfstab_ros.supervisor.arbiter import Arbiter, Kind

OK, WARN, ERROR = 0, 1, 2


def output_name(arbiter: Arbiter) -> str:
    """What the last command published: nominal, nudge, hold or stop."""
    kind = arbiter.last.kind
    return 'nudge' if kind is Kind.ACTION else kind.value


def status(arbiter: Arbiter, active: bool) -> tuple[int, str]:
    """Return the level and message describing the current situation."""
    if not active:
        return ERROR, arbiter.status
    if arbiter.last.kind is Kind.STOP:
        return ERROR, f'stopping: {arbiter.last.reason}'
    if not arbiter.enabled:
        return WARN, 'disabled: passing the nominal command through'
    if arbiter.recovering:
        return WARN, 'recovering: stabilizing nudges'
    return OK, 'safe: nominal command passed through'


def broken_actions(arbiter: Arbiter) -> str:
    """The actions the strategy's fault detector holds broken, by name ('' for none)."""
    stabilizer = arbiter.stabilizer
    broken = getattr(stabilizer, 'broken_actions', ())
    if stabilizer is None or not broken:
        return ''
    names = stabilizer.model.actions
    return ' '.join(names[a] if 0 <= a < len(names) else str(a) for a in broken)


def diagnostic_values(arbiter: Arbiter, model: Any, *, lifecycle: str, trigger: str,
                      errors: int, model_path: str) -> dict[str, Any]:
    """Return the key values of the supervisor's diagnostic status (docs/supervisor.md)."""
    a = arbiter
    d = a.decision
    sigma = ''
    if d is not None and d.sigma is not None and model is not None:
        sigma = model.changes.labels[d.sigma]
    stopped = a.last.kind is Kind.STOP
    chose = d is not None and d.sigma is not None
    return {
        'lifecycle': lifecycle, 'trigger': trigger,
        'enabled': a.enabled, 'learning': a.learning,
        'output': output_name(a),
        'mode': 'stop' if stopped and d is None else (d.mode.value if d is not None else ''),
        'd_Z': f'{d.distance_to_safety:.6g}' if d is not None else '',
        'target': json.dumps(list(d.target)) if d is not None and d.target else '',
        'sigma': sigma,
        'P(sigma|a)': f'{d.probability:.4f}' if d is not None and chose else '',
        'confidence': f'{d.confidence:.4f}' if d is not None and chose else '',
        'nudges': a.nudges,
        'recoveries started': a.recoveries['started'],
        'recoveries ended': a.recoveries['ended'],
        'recoveries aborted': a.recoveries['aborted'],
        'retargets': getattr(a.stabilizer, 'retargets', 0),
        'last recovery time': '' if a.last_recovery_time is None else a.last_recovery_time,
        'rejected inputs': a.rejected, 'last rejection': a.last_rejection,
        'stop reason': a.last.reason if stopped else '',
        'learned transitions': a.learned, 'clock jumps': a.clock_jumps,
        'broken actions': broken_actions(a),
        'internal errors': errors,
        'visited states': len(model.visited) if model is not None else 0,
        'model': model_path,
    }
