"""Offline what-if: what the supervisor did or would do over a recorded log, and why.

The log's messages are given, in the order they reached the node (:mod:`selfstab_ros.offline.
feed`), to the node's own :class:`~selfstab_ros.supervisor.arbiter.Arbiter`, built from what
the supervisor ran (:mod:`selfstab_ros.offline.setup`: the params files given, else the
supervisor config recorded in the log, then ``-p`` overrides). Every state is answered by a
command of the arbiter, with its kind and reason; so the what-if over a log with no supervisor
in it says what one would have done, and one over a supervised log says why it did what it did.

When the log holds the supervisor's ``cmd``, each recorded command is matched with the next
one the arbiter published (the same stream: a recorded cmd answers the inputs that arrived
before it). For the timer trigger each recorded cmd is the tick at its time; for the event
triggers a recorded cmd the inputs before it do not explain is the watchdog's tick at its time,
or (a recorder logs a cmd before the input it answered when that input was on another queue)
the answer to an input arriving within ``order_window`` after it. Without a recorded cmd the
timer runs at ``rate_hz``.

Where the log cannot tell the order the node took its inputs in (``state`` trigger: a nominal
that arrived within ``order_window`` before a state; ``timer``: inputs within the window
before a tick; ``paired`` decides the same in either order), both orders are run, and a recorded
cmd only the other order reproduces is reported as such, with the arbiter going on from there,
not as a disagreement. A supervisor config recorded later in the log (a parameter change)
is applied when it arrives, as the node applied it.
"""
from __future__ import annotations

import copy
import json
import math
import os
import re
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from selfstab_ros.core import SafetyModel
from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.offline.feed import (
    ArbiterFeed,
    Arrival,
    arrivals,
    genuine_publish_times,
    log_problems,
    open_log_checked,
)
from selfstab_ros.offline.setup import Setup, Sources, resolve_setup
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare
from selfstab_ros.supervisor.arbiter import Command, Kind
from selfstab_ros.supervisor.inputs import BAD_INPUT, command_value


@dataclass(frozen=True)
class WhatIfConfig:
    """What to read and how to decide (see :mod:`selfstab_ros.offline.setup`).

    Attributes:
        state_topic, nominal_topic, cmd_topic, events_topic, episodes_topic: recorded topics
            (None: the ones the recorded supervisor config names, else the node's names); a
            name finds ``/name`` or a unique ``.../name``.
        params_files: the node's ``--params-file`` files (none: the recorded config).
        params_file: one more params file, applied before ``params_files``.
        overrides: ``-p NAME:=VALUE`` items, applied last.
        node_name: the params files' node section, and the recorded supervisor to use.
        order_window: seconds after a recorded cmd within which an input it answered may
            have been logged (a recorder logs topics from several queues).
        allow_damaged: analyse a damaged log (what is readable) instead of refusing it.
        by_publish_time: order by publish time (None: when the log's are genuine).

    """

    state_topic: str | None = None
    nominal_topic: str | None = None
    cmd_topic: str | None = None
    events_topic: str | None = None
    episodes_topic: str | None = None
    params_files: tuple[str, ...] = ()
    params_file: str | None = None
    overrides: tuple[str, ...] = ()
    node_name: str = 'supervisor'
    order_window: float = 0.01
    allow_damaged: bool = False
    by_publish_time: bool | None = None

    def sources(self, model: str | os.PathLike[str] | SafetyModel | None) -> Sources:
        """The :class:`Sources` these options name."""
        topics = {role: name for role, name in (
            ('state', self.state_topic), ('nominal', self.nominal_topic),
            ('cmd', self.cmd_topic), ('events', self.events_topic),
            ('episodes', self.episodes_topic)) if name}
        files = ((self.params_file,) if self.params_file else ()) + tuple(self.params_files)
        return Sources(files, tuple(self.overrides), self.node_name, model, topics)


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


def check_order_window(seconds: float) -> None:
    """Raise ConfigError unless ``seconds`` is a finite, non-negative order window."""
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ConfigError(f'order_window must be finite and >= 0 seconds, got {seconds!r}')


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
    order_window: float = WhatIfConfig.order_window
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


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(float(x) == float(y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    return bool(a == b)


class Window(NamedTuple):
    """Inputs given within the order window before a decision the node may have taken first.

    ``before``: a copy of the arbiter and its feed from before the first of them; ``inputs``
    in the order given; ``decision``: the state deciding (``state`` trigger; None: the
    ``timer`` trigger's tick at the cmd) and ``rows``, the states it answered.
    """

    before: ArbiterFeed
    inputs: list[Arrival]
    decision: Arrival | None
    rows: list[int]  # the rows the decision answered (the state's)


class WhatIf:
    """One what-if run over one log: the arbiter fed, the answers and the matching kept."""

    def __init__(self, setup: Setup, window_ns: int) -> None:
        """Build the arbiter of ``setup``; ``window_ns`` is the order window."""
        self.setup = setup
        sup = setup.supervision
        self.arbiter = sup.new_arbiter(active=True)
        self.feed = ArbiterFeed(self.arbiter, sup.input_reader())
        self.window = window_ns
        self.has = set(setup.topics)
        self.trigger = sup.params.trigger
        self.values = dict(setup.values)
        self.changes = deque(setup.changes)
        self.t0: int | None = None
        #: one row per state: time, vector (None: unreadable), the answering command's kind,
        #: reason and the stabilizer's mode, whether the arbiter rejected the state, whether
        #: the command overrides the policy's
        self.rows: list[list[Any]] = []
        self.waiting: list[int] = []  # states whose answering command is still to come
        self.produced: deque[tuple[int, Command]] = deque()  # published, not yet matched
        #: every command the arbiter published: (time ns, kind, value, reason)
        self.published: list[tuple[int, str, Any, str]] = []
        self.recorded = self.reproduced = self.reordered = self.other_order = 0
        self.open: Window | None = None  # the order window around the coming decision
        self.disagreements: list[Disagreement] = []
        self.recovery_times: list[float] = []
        self.extents: list[float] = []
        self.kinds: dict[str, int] = {}
        self.recorded_times: list[float] = []
        self.events_seen = 0

    def _seconds(self, t: int) -> float:
        return (t - (self.t0 if self.t0 is not None else t)) / 1e9

    def _tally(self, command: Command, sign: int) -> None:
        """Count (``sign`` 1) or take back (-1) a command's recovery events."""
        for ev in command.events:
            for kind, value, values in (('ended', ev.steps, self.recovery_times),
                                        ('started', ev.extent, self.extents)):
                if ev.kind == kind and value is not None:
                    if sign > 0:
                        values.append(value)
                    elif value in values:
                        values.remove(value)

    def _answer(self, rows: list[int], command: Command) -> None:
        mode = command.decision.mode.value if command.decision is not None else ''
        # a command overrides the policy's unless it passes it through or there is none yet
        overrides = command.kind is not Kind.NOMINAL and command.stop_kind != 'no nominal'
        for k in rows:
            row = self.rows[k]
            row[2], row[3], row[4], row[6] = command.kind.value, command.reason, mode, overrides

    def took(self, t: int, command: Command | None) -> None:
        """The arbiter published ``command`` at ``t`` (None: nothing)."""
        if command is None:
            return
        self._tally(command, 1)
        self._answer(self.waiting, command)
        self.waiting = []
        value = self.setup.supervision.command_value(command)
        self.published.append((t, command.kind.value, value, command.reason))
        if 'cmd' in self.has:
            self.produced.append((t, command))

    def give(self, a: Arrival, ahead: deque[Arrival] | None = None) -> None:
        """Give one input arrival (a state, a nominal, a tick) to the arbiter.

        ``ahead``: the arrivals after it, to see whether the log can tell its order.
        """
        w = self.open
        if w is not None and w.decision is not None:
            self.open = None  # an input between a decision and its cmd: one order only
        elif w is not None and self.trigger == 'state' and a.role == 'state':
            self._give(self.feed, a)
            self.open = w._replace(decision=a, rows=[len(self.rows) - 1])
            return
        elif w is not None:
            w.inputs.append(a)
        elif ahead is not None and self._opens_window(a, ahead):
            self.open = Window(self._copy(), [a], None, [])
        self._give(self.feed, a)

    def _give(self, feed: ArbiterFeed, a: Arrival, *, keep: bool = True) -> Command | None:
        """Give ``a`` to ``feed``; ``keep``: it is the run's own (rows and commands kept)."""
        t = a.time
        command: Command | None = None
        if a.role == 'state':
            if 'nominal' not in self.has:  # no policy recorded: its command taken as given
                given = feed.given_nominal(t)
                if keep:
                    self.took(t, given)
            rejected = feed.arbiter.rejected
            command, reading = feed.state(t, a.message)
            if keep:
                if self.t0 is None:
                    self.t0 = t
                self.rows.append([t, reading.state, '', 'no command answered it (the log '
                                  'ends)', '', feed.arbiter.rejected > rejected, False])
                self.waiting.append(len(self.rows) - 1)
        elif a.role == 'nominal':
            command = feed.nominal(t, a.message)[0]
        elif a.role == 'tick':
            command = feed.tick(t)
        if keep:
            self.took(t, command)
        return command

    def _opens_window(self, a: Arrival, ahead: deque[Arrival]) -> bool:
        """Whether the next decision after input ``a`` may have been taken before it."""
        if 'cmd' not in self.has or self.window <= 0 or a.role not in ('state', 'nominal'):
            return False
        # the decision, and the inputs that may come between (paired: either order decides
        # the same pair)
        deciding, between = {'state': ('state', ('nominal',)),
                             'timer': ('cmd', ('state', 'nominal'))}.get(self.trigger, ('', ()))
        if not deciding or (self.trigger == 'state' and a.role != 'nominal'):
            return False
        for nxt in ahead:
            if nxt.time > a.time + self.window:
                return False
            if nxt.role == deciding:
                return True
            if nxt.role not in between and nxt.role in ('state', 'nominal', 'cmd'):
                return False
        return False

    def _copy(self) -> ArbiterFeed:
        """An independent copy of the arbiter and its feed (the model shared unless learning)."""
        memo: dict[int, Any] = {}
        stab = self.arbiter.stabilizer
        if stab is not None and not self.arbiter.learning:
            memo[id(stab.model)] = stab.model
            targets = getattr(stab, '_targets', None)
            if targets is not None:
                memo[id(targets)] = targets
        return copy.deepcopy(self.feed, memo)

    def _other_orders(self, w: Window, t: int, recorded: Any, mine: Command) -> bool:
        """Try the decision before the window's last inputs; adopt an order reproducing the cmd.

        The fewest inputs moved first: the decision before the last one, the last two, ... all
        of them. Returns whether one reproduced ``recorded``.
        """
        sup = self.setup.supervision
        n = len(w.inputs)
        for cut in range(n - 1, -1, -1):
            other = copy.deepcopy(w.before, {id(sup.model): sup.model}) if cut else w.before
            for b in w.inputs[:cut]:
                self._give(other, b, keep=False)
            answer = (self._give(other, w.decision, keep=False) if w.decision is not None
                      else other.tick(t))
            if answer is None or not _same(sup.command_value(answer), recorded):
                continue
            for b in w.inputs[cut:]:
                self._give(other, b, keep=False)
            # the window's states given after the decision wait for the next one
            late = sum(1 for b in w.inputs[cut:] if b.role == 'state')
            self._adopt(other, mine, answer, w.rows[:len(w.rows) - late],
                        w.rows[len(w.rows) - late:])
            return True
        return False

    def _adopt(self, feed: ArbiterFeed, mine: Command, answer: Command, rows: list[int],
               later: list[int]) -> None:
        """Go on with the arbiter that took the inputs in the other order."""
        self.feed, self.arbiter = feed, feed.arbiter
        self._tally(mine, -1)
        self._tally(answer, 1)
        self._answer(rows, answer)
        t = self.published[-1][0]  # the decision's command was the last published
        self.published[-1] = (t, answer.kind.value, self.setup.supervision.command_value(answer),
                              answer.reason)
        for k in later:  # given after the decision in that order: not answered yet
            self.rows[k][2:5] = ['', 'no command answered it (the log ends)', '']
            self.rows[k][6] = False
        self.waiting = [*later, *self.waiting]
        self.other_order += 1

    def settle(self, a: Arrival, ahead: deque[Arrival]) -> None:
        """Match a recorded cmd with the arbiter's command (see the module docstring)."""
        self.recorded += 1
        t = a.time
        w, self.open = self.open, None
        try:
            recorded = command_value(a.message, self.setup.supervision.params.cmd_type)
        except BAD_INPUT as exc:
            self.disagreements.append(Disagreement(self._seconds(t), None, None, '',
                                                   f'unreadable recorded cmd: {exc}'))
            return
        sup = self.setup.supervision
        if not self.produced:
            if w is not None and w.decision is None:
                w = w._replace(rows=list(self.waiting))  # the timer's tick answers these
            self.took(t, self.feed.tick(t))
        elif w is not None and w.decision is None:
            w = None  # the timer trigger's window closes at its tick only
        reordered = False
        while not self.produced and ahead and ahead[0].role in ('state', 'nominal') \
                and ahead[0].time <= t + self.window:
            self.give(ahead.popleft())
            reordered = True
        if not self.produced:
            self.disagreements.append(Disagreement(self._seconds(t), recorded, None, '',
                                                   'the arbiter published nothing here'))
            return
        _, mine = self.produced.popleft()
        value = sup.command_value(mine)
        if _same(value, recorded):
            self.reproduced += 1
            self.reordered += reordered
        elif w is not None and not self.produced and self._other_orders(w, t, recorded, mine):
            self.reproduced += 1
        else:
            self.disagreements.append(Disagreement(self._seconds(t), recorded, value,
                                                   mine.kind.value, mine.reason))

    def apply_config(self, t: int) -> None:
        """Apply the recorded parameter changes published before ``t``."""
        while self.changes and self.changes[0][0] <= t:
            _, config = self.changes.popleft()
            new = dict(config.parameters)
            changed = {k: v for k, v in new.items() if self.values.get(k) != v
                       and k in supervisor_params.SPECS}
            self.values = new
            if not changed:
                continue
            self.open = None
            sup = self.setup.supervision
            try:
                params = sup.params.replace(changed)
                prepare.apply_changes(sup, self.arbiter, params, changed)
            except SelfStabError as exc:
                self.setup.warnings.append(f'a recorded parameter change at '
                                           f't={self._seconds(t):.3f} s was not applied: {exc}')
                continue
            self.feed.inputs = sup.input_reader()
            self.trigger = sup.params.trigger

    def event(self, a: Arrival) -> None:
        """A recorded supervisor event: counted for the report."""
        self.events_seen += 1
        try:
            body = json.loads(a.message.data)
        except (ValueError, AttributeError, TypeError):
            return
        kind = str(body.get('kind', '?')) if isinstance(body, dict) else '?'
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        if kind == 'ended' and isinstance(body.get('steps'), (int, float)):
            self.recorded_times.append(float(body['steps']))

    def run(self, stream: Iterator[Arrival]) -> None:
        """Give every arrival, with the order window ahead of each read."""
        ahead: deque[Arrival] = deque()
        exhausted = False
        look = 'cmd' in self.has and self.window > 0
        while True:
            if not ahead:
                nxt = next(stream, None)
                if nxt is None:
                    break
                ahead.append(nxt)
            a = ahead.popleft()
            if look:
                while not exhausted and (not ahead or ahead[-1].time <= a.time + self.window):
                    nxt = next(stream, None)
                    if nxt is None:
                        exhausted = True
                    else:
                        ahead.append(nxt)
            if self.changes:
                self.apply_config(a.time)
            if a.role == 'cmd':
                self.settle(a, ahead)
            elif a.role == 'events':
                self.event(a)
            elif a.role in ('state', 'nominal', 'tick'):
                self.give(a, ahead)
        end = self.rows[-1][0] if self.rows else 0
        sup = self.setup.supervision
        for t, mine in self.produced:
            self.disagreements.append(Disagreement(
                self._seconds(t if t else end), None, sup.command_value(mine), mine.kind.value,
                f'not recorded: {mine.reason}'))

    def result(self, path: Path, order: str, warnings: list[str],
               order_window: float) -> WhatIfResult:
        """Return the result of the run."""
        model = self.setup.supervision.model
        n, dim = len(self.rows), model.dim
        times = np.array([r[0] for r in self.rows], dtype=np.int64)
        first = int(times[0]) if n else 0
        states = np.full((n, dim), np.nan)
        d_z = np.full(n, np.nan)
        safe = np.zeros(n, bool)
        legit = np.zeros(n, bool)
        for k, row in enumerate(self.rows):
            vec = row[1]
            if vec is not None:
                states[k] = vec
                d_z[k] = model.distance_to_safety(vec)
                safe[k] = model.is_safe(vec)
                legit[k] = model.is_legitimate(vec)
        kinds = [r[2] for r in self.rows]
        arb = self.arbiter
        return WhatIfResult(
            path=path, steps=n, duration=(int(times[-1]) - first) / 1e9 if n else 0.0,
            time=(times - first) / 1e9, states=states, distance_to_safety=d_z, safe=safe,
            legitimate=legit, kind=kinds, reason=[r[3] for r in self.rows],
            mode=[r[4] for r in self.rows],
            would_override=np.array([r[6] for r in self.rows], bool),
            recoveries={'started': arb.recoveries['started'], 'ended': arb.recoveries['ended'],
                        'aborted': arb.recoveries['aborted'], 'nudges': arb.nudges,
                        'mean_time': _mean(self.recovery_times),
                        'max_time': max(self.recovery_times) if self.recovery_times else None,
                        'mean_extent': _mean(self.extents)},
            recorded_events={'messages': self.events_seen, 'kinds': self.kinds,
                             'mean_time': _mean(self.recorded_times)},
            parameters_from=self.setup.parameters_from, model_from=self.setup.model_from,
            trigger=self.trigger, topics=dict(self.setup.topics), order=order,
            rejected_states=sum(1 for r in self.rows if r[5]),
            recorded_cmds=self.recorded, reproduced_cmds=self.reproduced,
            disagreements=self.disagreements, reordered_cmds=self.reordered,
            other_order_cmds=self.other_order,
            order_window=order_window, warnings=warnings,
            learned_model=(arb.stabilizer.model if arb.learning and arb.stabilizer is not None
                           else None), learned=arb.learned,
            state_names=tuple(model.state_names),
            published=[((t - first) / 1e9, k, v, r) for t, k, v, r in self.published])


def run_what_if(path: str | os.PathLike[str],
                model: str | os.PathLike[str] | SafetyModel | None = None,
                config: WhatIfConfig | None = None, *,
                png: str | os.PathLike[str] | None = None) -> WhatIfResult:
    """Run the what-if over a log; optionally write the PNG timeline.

    ``model`` None: the parameters' ``model_path`` (e.g. the one the recorded supervisor
    loaded).

    Raises:
        RecordingError: the log cannot be read; DamagedLogError: it is damaged and
            ``allow_damaged`` is off.
        ModelFormatError: a bad model file.
        ConfigError: no state topic, bad parameters or overrides, parameters that do not fit
            the model, a bad ``order_window``.

    """
    cfg = config or WhatIfConfig()
    check_order_window(cfg.order_window)
    log = open_log_checked(path, cfg.allow_damaged)
    setup = resolve_setup(log, cfg.sources(model))
    roles = {topic: role for role, topic in setup.topics.items()}
    sup = setup.supervision
    window = int(round(cfg.order_window * 1e9))
    by_publish = cfg.by_publish_time
    if by_publish is None:
        by_publish = genuine_publish_times(log, list(roles))
    whatif = WhatIf(setup, window)
    ticks = sup.params.rate_hz if 'cmd' not in roles.values() else 0.0
    stats: dict[str, int] = {}
    whatif.run(arrivals(log, roles, by_publish_time=by_publish, tick_hz=ticks, stats=stats))
    warnings = [*setup.warnings, *whatif.feed.warnings]
    if stats.get('late'):
        warnings.append(f'{stats["late"]} messages reached the recorder more than 5 s after '
                        'they were published: taken as they came')
    warnings += log_problems(log)
    order = 'publish-time' if by_publish else 'log-time'
    result = whatif.result(log.path, order, warnings, cfg.order_window)
    if png is not None:
        write_timeline(result, png)
    return result


def write_timeline(result: WhatIfResult, path: str | os.PathLike[str],
                   state_names: Sequence[str] = ()) -> Path:
    """Write the PNG timeline: state, d_Z, Z and L, and the overridden steps."""
    state_names = tuple(state_names) or result.state_names
    import matplotlib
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


__all__ = ['Disagreement', 'ReasonCount', 'WhatIf', 'WhatIfConfig', 'WhatIfResult',
           'check_order_window', 'reason_key', 'run_what_if', 'write_timeline']
