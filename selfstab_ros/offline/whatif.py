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
is applied when it arrives, as the node applied it, except to the parameters given with ``-p``.
"""
from __future__ import annotations

import copy
import json
import math
import os
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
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
from selfstab_ros.offline.report import (
    ORDER_WINDOW,
    Disagreement,
    ReasonCount,
    WhatIfResult,
    reason_key,
    write_timeline,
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
    order_window: float = ORDER_WINDOW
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


def check_order_window(seconds: float) -> None:
    """Raise ConfigError unless ``seconds`` is a finite, non-negative order window."""
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ConfigError(f'order_window must be finite and >= 0 seconds, got {seconds!r}')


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
        #: the recorded config's parameters as of now (changes are told apart from these)
        self.ran = dict(setup.config.parameters) if setup.config is not None else {}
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
        """Apply the recorded parameter changes published before ``t`` (not the overridden)."""
        while self.changes and self.changes[0][0] <= t:
            _, config = self.changes.popleft()
            new = dict(config.parameters)
            changed = {k: v for k, v in new.items() if self.ran.get(k) != v
                       and k in supervisor_params.SPECS and k not in self.setup.overridden}
            self.ran = new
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


def result_of(run: WhatIf, path: Path, order: str, warnings: list[str],
              order_window: float) -> WhatIfResult:
    """Return the result of a what-if run."""
    model = run.setup.supervision.model
    n, dim = len(run.rows), model.dim
    times = np.array([r[0] for r in run.rows], dtype=np.int64)
    first = int(times[0]) if n else 0
    states = np.full((n, dim), np.nan)
    d_z = np.full(n, np.nan)
    safe = np.zeros(n, bool)
    legit = np.zeros(n, bool)
    for k, row in enumerate(run.rows):
        vec = row[1]
        if vec is not None:
            states[k] = vec
            d_z[k] = model.distance_to_safety(vec)
            safe[k] = model.is_safe(vec)
            legit[k] = model.is_legitimate(vec)
    kinds = [r[2] for r in run.rows]
    arb = run.arbiter
    return WhatIfResult(
        path=path, steps=n, duration=(int(times[-1]) - first) / 1e9 if n else 0.0,
        time=(times - first) / 1e9, states=states, distance_to_safety=d_z, safe=safe,
        legitimate=legit, kind=kinds, reason=[r[3] for r in run.rows],
        mode=[r[4] for r in run.rows],
        would_override=np.array([r[6] for r in run.rows], bool),
        recoveries={'started': arb.recoveries['started'], 'ended': arb.recoveries['ended'],
                    'aborted': arb.recoveries['aborted'], 'nudges': arb.nudges,
                    'mean_time': _mean(run.recovery_times),
                    'max_time': max(run.recovery_times) if run.recovery_times else None,
                    'mean_extent': _mean(run.extents)},
        recorded_events={'messages': run.events_seen, 'kinds': run.kinds,
                         'mean_time': _mean(run.recorded_times)},
        parameters_from=run.setup.parameters_from, model_from=run.setup.model_from,
        trigger=run.trigger, topics=dict(run.setup.topics), order=order,
        rejected_states=sum(1 for r in run.rows if r[5]),
        recorded_cmds=run.recorded, reproduced_cmds=run.reproduced,
        disagreements=run.disagreements, reordered_cmds=run.reordered,
        other_order_cmds=run.other_order,
        order_window=order_window, warnings=warnings,
        learned_model=(arb.stabilizer.model if arb.learning and arb.stabilizer is not None
                       else None), learned=arb.learned,
        state_names=tuple(model.state_names),
        published=[((t - first) / 1e9, k, v, r) for t, k, v, r in run.published])


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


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
    result = result_of(whatif, log.path, order, warnings, cfg.order_window)
    if png is not None:
        write_timeline(result, png)
    return result


__all__ = ['Disagreement', 'ReasonCount', 'WhatIf', 'WhatIfConfig', 'WhatIfResult',
           'check_order_window', 'reason_key', 'run_what_if', 'write_timeline']
