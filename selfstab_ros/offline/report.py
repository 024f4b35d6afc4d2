"""The what-if's report: per-state answers, the recorded commands, reasons and recoveries.

:class:`WhatIfResult` is what :func:`selfstab_ros.offline.whatif.run_what_if` returns:
``to_text`` (the headline 'recorded commands reproduced: K of N', the overridden steps per
reason with the first time each occurred, the recoveries), ``to_dict`` (``--json``), and
:func:`write_timeline` the PNG. Pure: no rclpy.
"""
from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core import SafetyModel
from selfstab_ros.supervisor.arbiter import Kind

#: the order window's default, in seconds
ORDER_WINDOW = 0.01


@dataclass(frozen=True)
class Disagreement:
    """A recorded command the arbiter does not reproduce (or one it published unrecorded).

    ``time``: seconds since the first state; ``recorded`` / ``what_if``: the command values
    (None: none); ``kind`` and ``reason``: the arbiter's for its command.
    """

    time: float
    recorded: Any
    what_if: Any
    kind: str
    reason: str


@dataclass(frozen=True)
class ReasonCount:
    """Steps overridden for one reason: ``kind`` of command, how many, the first time."""

    kind: str
    reason: str
    steps: int
    first: float
    example: str


_NUMBER = re.compile(r'-?\d+(\.\d+)?(e[-+]?\d+)?')


def reason_key(reason: str) -> str:
    """The reason with its numbers left out, so the same cause counts as one."""
    return _NUMBER.sub('#', reason)


@dataclass
class WhatIfResult:
    """Per-state arrays and the summary of a what-if run (``to_text``, ``to_dict``)."""

    path: Path
    steps: int
    duration: float
    time: np.ndarray
    states: np.ndarray
    distance_to_safety: np.ndarray
    safe: np.ndarray
    legitimate: np.ndarray
    kind: list[str]  # the kind of the command answering each state (nominal, action, hold,
    #: stop; '' when none did: the log ended first)
    reason: list[str]  # its reason
    mode: list[str]  # the stabilizer's mode (safe, nudge, hold, stop, nominal; '' none)
    #: the answering command overrides the policy's: it is no nominal passed through, and a
    #: nominal had come (a stop before the first nominal overrides nothing)
    would_override: np.ndarray
    recoveries: dict[str, Any]
    recorded_events: dict[str, Any]
    parameters_from: str = ''
    model_from: str = ''
    trigger: str = ''
    topics: dict[str, str] = field(default_factory=dict)
    order: str = 'log time'
    rejected_states: int = 0
    recorded_cmds: int = 0
    reproduced_cmds: int = 0
    disagreements: list[Disagreement] = field(default_factory=list)
    #: reproduced by the answer to an input logged after the cmd, within the order window
    reordered_cmds: int = 0
    #: reproduced only with inputs within the order window taken in the other order (the
    #: log cannot tell which order the node took them in)
    other_order_cmds: int = 0
    order_window: float = ORDER_WINDOW
    warnings: list[str] = field(default_factory=list)
    learned_model: SafetyModel | None = None
    learned: int = 0
    state_names: tuple[str, ...] = ()
    #: every command the arbiter published: (seconds since the first state, kind, the value
    #: published, reason)
    published: list[tuple[float, str, Any, str]] = field(default_factory=list)

    @property
    def matched_cmds(self) -> int:
        """Recorded commands reproduced (the headline's K)."""
        return self.reproduced_cmds

    def interventions(self) -> list[tuple[float, float, int]]:
        """Return ``(start s, end s, steps)`` of each run of consecutive overridden steps."""
        out = []
        k, n = 0, len(self.would_override)
        while k < n:
            if self.would_override[k]:
                j = k
                while j + 1 < n and self.would_override[j + 1]:
                    j += 1
                out.append((float(self.time[k]), float(self.time[j]), j - k + 1))
                k = j + 1
            else:
                k += 1
        return out

    def reasons(self) -> list[ReasonCount]:
        """The overridden steps by kind and reason (numbers left out), most first."""
        return self._counts(np.flatnonzero(self.would_override))

    def other_answers(self) -> list[ReasonCount]:
        """The steps answered neither by an override nor by the nominal, by kind and reason.

        A stop before the first nominal (nothing to override), or no answer (the log ends).
        """
        return self._counts([k for k in range(self.steps) if not self.would_override[k]
                             and self.kind[k] != Kind.NOMINAL.value])

    def _counts(self, steps: Any) -> list[ReasonCount]:
        found: dict[tuple[str, str], list[Any]] = {}
        for k in steps:
            key = (self.kind[k], reason_key(self.reason[k]))
            entry = found.setdefault(key, [0, float(self.time[k]), self.reason[k]])
            entry[0] += 1
        return sorted((ReasonCount(kind, reason, n, first, example)
                       for (kind, reason), (n, first, example) in found.items()),
                      key=lambda r: (-r.steps, r.first))

    def to_dict(self) -> dict[str, Any]:
        """Return the summary and every overridden step as JSON-serialisable values."""
        overridden = np.flatnonzero(self.would_override)
        return {
            'file': str(self.path), 'states': self.steps, 'duration_s': self.duration,
            'parameters_from': self.parameters_from, 'model': self.model_from,
            'trigger': self.trigger, 'topics': self.topics, 'order': self.order,
            'recorded_commands': self.recorded_cmds,
            'recorded_commands_reproduced': self.reproduced_cmds,
            'reproduced_with_an_input_logged_after_the_cmd': self.reordered_cmds,
            'reproduced_in_the_other_order': self.other_order_cmds,
            'order_window_s': self.order_window,
            'overridden_steps': len(overridden), 'interventions': len(self.interventions()),
            'rejected_states': self.rejected_states,
            'reasons': [r.__dict__ for r in self.reasons()],
            'other_answers': [r.__dict__ for r in self.other_answers()],
            'recoveries': self.recoveries, 'recorded_events': self.recorded_events,
            'disagreements': [d.__dict__ for d in self.disagreements],
            'overridden': [{'time': float(self.time[k]), 'kind': self.kind[k],
                            'reason': self.reason[k]} for k in overridden],
            'warnings': self.warnings,
        }

    def to_text(self) -> str:
        """Return the report: the headline, each reason's count and first time, the rest."""
        lines = [f'what-if over {self.path}: {self.steps} states, {self.duration:.2f} s '
                 f'(trigger {self.trigger}, inputs in {self.order} order)',
                 f'  parameters: {self.parameters_from}', f'  model: {self.model_from}']
        if self.recorded_cmds:
            lines.append(f'  recorded commands reproduced: {self.reproduced_cmds} of '
                         f'{self.recorded_cmds}')
            window = f'{1e3 * self.order_window:g} ms'
            if self.reordered_cmds:
                lines.append(f'    {self.reordered_cmds} of them answer an input logged after '
                             f'the cmd (within the order window, {window})')
            if self.other_order_cmds:
                lines.append(f'    {self.other_order_cmds} of them with inputs that arrived '
                             f'within {window} of the decision taken in the other order: the '
                             'log cannot tell which order the node took them in')
            for d in self.disagreements[:20]:
                lines.append(f'    t={d.time:.3f} s: recorded {d.recorded!r}, what-if '
                             f'{d.what_if!r} ({d.kind}: {d.reason})')
            if len(self.disagreements) > 20:
                lines.append(f'    ... {len(self.disagreements) - 20} more (--json lists all)')
        else:
            lines.append('  recorded commands: none in the log (nothing to reproduce)')
        overridden = int(self.would_override.sum())
        lines.append(f'  overridden steps: {overridden} of {self.steps} in '
                     f'{len(self.interventions())} interventions')
        for r in self.reasons():
            lines.append(f'    {r.kind} ({r.example}): {r.steps} step'
                         f'{"s" if r.steps != 1 else ""}, first at t={r.first:.3f} s')
        for r in self.other_answers():
            lines.append(f'  no override, {r.kind} ({r.example}): {r.steps} step'
                         f'{"s" if r.steps != 1 else ""}, first at t={r.first:.3f} s')
        if self.rejected_states:
            lines.append(f'  rejected states: {self.rejected_states}')
        rec = self.recoveries
        lines.append(f'  recoveries: {rec["started"]} started, {rec["ended"]} ended, '
                     f'{rec["aborted"]} aborted; recovery time mean {_fmt(rec["mean_time"])} '
                     f'max {_fmt(rec["max_time"])} steps; extent mean '
                     f'{_fmt(rec["mean_extent"])}; nudges {rec["nudges"]}')
        ev = self.recorded_events
        if ev['messages']:
            lines.append(f'  recorded supervisor events: {ev["kinds"]}; recorded recovery '
                         f'time mean {_fmt(ev["mean_time"])} steps')
        if self.learned_model is not None:
            lines.append(f'  learned: {self.learned} transitions')
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def _fmt(x: float | None) -> str:
    return '-' if x is None else f'{x:.2f}'


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def write_timeline(result: WhatIfResult, path: str | os.PathLike[str],
                   state_names: Sequence[str] = ()) -> Path:
    """Write the PNG timeline: state, d_Z, Z and L, and the overridden steps."""
    state_names = tuple(state_names) or result.state_names
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = result.time
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(11, 8), constrained_layout=True)
    for i in range(result.states.shape[1] if result.states.ndim == 2 else 0):
        label = state_names[i] if i < len(state_names) else f'x{i}'
        axes[0].plot(t, result.states[:, i], lw=0.8, label=label)
    axes[0].set_ylabel('state')
    if result.states.ndim == 2 and result.states.shape[1] <= 8:
        axes[0].legend(loc='upper right', fontsize='small', ncol=4)
    axes[1].plot(t, result.distance_to_safety, lw=0.8, color='tab:red')
    axes[1].set_ylabel('d_Z')
    axes[2].step(t, result.safe.astype(int), where='post', lw=0.8, label='Z')
    axes[2].step(t, result.legitimate.astype(int) * 0.9, where='post', lw=0.8, label='L (x0.9)')
    axes[2].set_ylabel('Z, L')
    axes[2].set_ylim(-0.1, 1.1)
    axes[2].legend(loc='upper right', fontsize='small')
    axes[3].step(t, result.would_override.astype(int), where='post', lw=0.8,
                 label='overridden (what-if)')
    axes[3].set_ylabel('override')
    axes[3].set_ylim(-0.1, 1.1)
    axes[3].set_xlabel('time since first state [s]')
    axes[3].legend(loc='upper right', fontsize='small')
    axes[0].set_title(f'what-if timeline: {result.path.name}')
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


__all__ = ['ORDER_WINDOW', 'Disagreement', 'ReasonCount', 'WhatIfResult', 'reason_key',
           'write_timeline']
