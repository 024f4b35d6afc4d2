"""The supervisor's one decision rule, pure: input freshness and validation, decision -> command.

The :class:`Arbiter` is what the supervisor node, the offline what-if, learning from logs, the
experiments and the rollouts all call, so what is measured offline is what runs on the robot.
It is driven by explicit timestamps and plain values (no rclpy, no messages):

* ``on_state(now_ns, state, error=..., stamp_ns=..., clock_ns=...)``: a state arrived (already
  converted to a vector by an adapter, or ``error`` saying why it could not be);
* ``on_nominal(now_ns, action, error=..., payload=..., stamp_ns=..., clock_ns=...)``: the
  policy's command arrived; ``action`` is the action index it amounts to (None: it is no
  configured action, e.g. an idle twist), ``payload`` what to publish when it is passed through;
* ``tick(now_ns)``: the control timer fired;
* ``set_active``, ``set_enabled``, ``set_learning``, ``set_stabilizer``, ``set_config``: the
  lifecycle, ``~/enable``, ``~/learn`` and parameter changes.

Each input method returns the :class:`Command` to publish now, or None when nothing is due
(which depends on the configured trigger: ``timer`` publishes on ticks only; ``state`` on each
state and rejection; ``paired`` on each state + nominal pair and rejection; the event-driven
triggers also publish on ticks whenever the input is stale or bad, the watchdog).
Paired, the nominal answering a rejected state (when states come first, the lock-step order)
pairs with nothing, so each later command still answers its own state and nominal
(docs/arbiter.md, pairing).

``now_ns`` is a monotonic clock (the node uses ``time.monotonic_ns``, offline tools the log
time); ``stamp_ns`` is a message's header stamp and ``clock_ns`` the node clock (ROS time) at
arrival, used only to validate stamps. The rule, as a table, is in docs/arbiter.md:

* input problem (inactive, no model, bad or stale or missing state or nominal): STOP;
* disabled: NOMINAL; Z holds: NOMINAL; Z fails and L holds: ACTION (the stabilizing nudge),
  or between nudges HOLD (``between_nudges: hold``) or NOMINAL (``between_nudges: nominal``);
  L fails or no recovery: STOP.

One staleness rule (:meth:`Arbiter.input_problem`) serves both the decision and the watchdog.
With the ``state`` trigger, a state that stays safe after an equal nominal gets the last safe
step's command in one step (:class:`~selfstab_ros.supervisor.arbiter_parts.SafeRepeat`): the
same command and the same changes as the whole rule (docs/arbiter.md, the safe-state shortcut).
A learning step is one control step: with learning on, the transition (state, action, next
state) is recorded when a fresh state is consumed and every command published since the
previous fresh state was the same configured action (a nudge, a nominal that is an action, the
hold or stop command when it equals an action); steps after an input problem are not learned.
The same transitions reach a strategy that judges them (``shield``'s fault detector), learning
on or off; a changed verdict is an event (``action_broken``, ``action_working``).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.faults import FaultEvent
from selfstab_ros.core.stabilizer import Decision, Mode, Stabilizer
from selfstab_ros.supervisor.arbiter_parts import (
    InputStamps,
    LatestInputs,
    LearningStep,
    Pairing,
    SafeRepeat,
    StabilizerHandoff,
)

FloatArray = NDArray[np.float64]

TRIGGERS = ('timer', 'state', 'paired')
BETWEEN_NUDGES = ('hold', 'nominal')
#: the categories of a stop command (``Command.stop_kind``)
INPUT_STOPS = ('inactive', 'bad state', 'bad nominal', 'no state', 'stale state', 'no nominal',
               'stale nominal')
DECISION_STOPS = ('illegitimate', 'no recovery', 'error')
#: stops that end the learning step and the decision behind the output (input problems)
_FORGETTING_STOPS = frozenset(INPUT_STOPS + ('error',))


class Kind(enum.Enum):
    """What a command publishes."""

    NOMINAL = 'nominal'  # the latest accepted nominal command (its payload)
    ACTION = 'action'    # the configured command of one action: the stabilizing nudge
    HOLD = 'hold'        # the configured hold command (recovery steps between nudges)
    STOP = 'stop'        # the configured stop command


@dataclass(frozen=True)
class ArbiterConfig:
    """The arbiter's parameters (see :func:`selfstab_ros.supervisor.prepare.arbiter_config`).

    Attributes:
        trigger: ``timer``, ``state`` or ``paired`` (module docstring).
        state_timeout_ns: a state older than this is stale.
        nominal_timeout_ns: a nominal command older than this is stale.
        between_nudges: what recovery steps between nudges publish: ``hold`` or ``nominal``.
        max_stamp_ahead_ns: reject a stamp further than this ahead of the node clock.
        stamp_jump_ns: a stamp this much older than the last accepted one, or a node clock
            going back this much, is a clock jump (sim restart, bag loop): re-anchor, warn.
        stop_action: the action index the stop command equals (None: no action's), for
            learning.
        hold_action: the same for the hold command.

    """

    trigger: str = 'timer'
    state_timeout_ns: int = 500_000_000
    nominal_timeout_ns: int = 500_000_000
    between_nudges: str = 'hold'
    max_stamp_ahead_ns: int = 1_000_000_000
    stamp_jump_ns: int = 1_000_000_000
    stop_action: int | None = None
    hold_action: int | None = None

    def __post_init__(self) -> None:
        if self.trigger not in TRIGGERS:
            raise ConfigError(f'trigger must be one of {list(TRIGGERS)}, got {self.trigger!r}')
        if self.between_nudges not in BETWEEN_NUDGES:
            raise ConfigError(f'between_nudges must be one of {list(BETWEEN_NUDGES)}, got '
                              f'{self.between_nudges!r}')
        for name in ('state_timeout_ns', 'nominal_timeout_ns', 'max_stamp_ahead_ns',
                     'stamp_jump_ns'):
            if int(getattr(self, name)) <= 0:
                raise ConfigError(f'{name} must be > 0, got {getattr(self, name)}')


@dataclass(frozen=True)
class Event:
    """Something the supervisor reports on ``supervisor_events``.

    ``kind``: ``stop`` (a new stop reason), ``rejected`` (an input was refused), ``clock_jump``
    (stamps re-anchored), a recovery event ``started`` / ``ended`` / ``aborted``, or a fault
    verdict ``action_broken`` / ``action_working`` (the reason names the action).
    """

    kind: str
    reason: str = ''
    extent: float | None = None
    steps: int | None = None
    nudges: int | None = None
    target: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON body fields (``seq`` and ``stamp`` are the publisher's)."""
        return {'kind': self.kind, 'extent': self.extent, 'steps': self.steps,
                'nudges': self.nudges, 'reason': self.reason,
                'target': list(self.target) if self.target is not None else None}


@dataclass(frozen=True)
class Command:
    """One command to publish and why.

    Attributes:
        kind: what to publish (:class:`Kind`).
        action: ACTION: the nudge's action index; NOMINAL: the action the nominal amounts to
            (None: no configured action); HOLD/STOP: the configured ``hold_action`` /
            ``stop_action``.
        reason: why, in words (the stop reason for STOP).
        events: what happened at this command, in order.
        payload: NOMINAL: the accepted nominal's payload (what the caller publishes).
        stop_kind: STOP: its category (``INPUT_STOPS`` or ``DECISION_STOPS``).
        decision: the stabilizer's decision when this command consumed a fresh state.
        step: whether this command is a control step (it consumed a fresh state).

    """

    kind: Kind
    action: int | None = None
    reason: str = ''
    events: tuple[Event, ...] = ()
    payload: Any = None
    stop_kind: str = ''
    decision: Decision | None = None
    step: bool = False


def command_for(decision: Decision, config: ArbiterConfig, inputs: LatestInputs,
                events: tuple[Event, ...]) -> Command:
    """Return a control step's command for a decision that is no stop (the rule's table).

    SAFE passes the latest nominal, and so does NOMINAL (a recovery's strategy kept it:
    minimal intervention); NUDGE publishes the nudge's action; between nudges (HOLD)
    the configured ``between_nudges``: the hold command or the nominal.
    """
    mode = decision.mode
    if mode is Mode.SAFE:
        return Command(Kind.NOMINAL, inputs.nominal_action, 'safe: Z holds', events,
                       payload=inputs.nominal_payload, decision=decision, step=True)
    if mode is Mode.NOMINAL:  # minimal intervention: the strategy kept the nominal
        return Command(Kind.NOMINAL, inputs.nominal_action, f'recovering, {decision.reason}',
                       events, payload=inputs.nominal_payload, decision=decision, step=True)
    if mode is Mode.NUDGE and decision.action is not None:
        return Command(Kind.ACTION, int(decision.action), 'stabilizing nudge', events,
                       decision=decision, step=True)
    why = decision.reason or 'between nudges'
    if config.between_nudges == 'nominal':
        return Command(Kind.NOMINAL, inputs.nominal_action, f'recovering, {why}: nominal',
                       events, payload=inputs.nominal_payload, decision=decision, step=True)
    return Command(Kind.HOLD, config.hold_action, f'recovering, {why}: hold', events,
                   decision=decision, step=True)


def fault_event(stabilizer: Stabilizer, verdict: FaultEvent) -> Event:
    """Return the event of a changed fault verdict, the action named."""
    names = stabilizer.model.actions
    name = names[verdict.action] if 0 <= verdict.action < len(names) else str(verdict.action)
    share = f'{100 * verdict.mean_z:.0f}%'
    if verdict.broken:
        return Event('action_broken', f'action {name!r} broken: {share} of its learned effect '
                     'showed in its last uses; not played until it works again')
    return Event('action_working', f'action {name!r} works again: {share} of its learned '
                 'effect showed in its last uses')


class _CommandTable:
    """:func:`command_for`, reusing the last safe step's command while it would be equal.

    Commands are immutable, so the common step (safe, no events, the same nominal) needs no
    new one.
    """

    __slots__ = ('_safe',)

    def __init__(self) -> None:
        self._safe: Command | None = None

    def command(self, decision: Decision, config: ArbiterConfig, inputs: LatestInputs,
                events: tuple[Event, ...]) -> Command:
        """Return ``command_for(decision, config, inputs, events)``."""
        if decision.mode is not Mode.SAFE or events:
            return command_for(decision, config, inputs, events)
        cached = self._safe
        if (cached is None or cached.decision is not decision
                or cached.payload is not inputs.nominal_payload
                or cached.action != inputs.nominal_action):
            cached = self._safe = command_for(decision, config, inputs, ())
        return cached


class ArbiterReadings:
    """What the arbiter's state says, read-only: its counters and the decision behind the output.

    The :class:`Arbiter` inherits these; they only read its parts.
    """

    stabilizer: Stabilizer | None
    last: Command
    _learning: LearningStep
    _stamps: InputStamps
    _in: LatestInputs
    _last_step: Command | None

    @property
    def learning(self) -> bool:
        """Whether control steps are learned (:meth:`set_learning`)."""
        return self._learning.learning

    @property
    def learned(self) -> int:
        """Transitions learned so far."""
        return self._learning.learned

    @property
    def clock_jumps(self) -> int:
        """Clock jumps seen (stamps re-anchored)."""
        return self._stamps.clock_jumps

    @property
    def not_learned(self) -> int:
        """Transitions the model refused (a malformed state, an unknown action)."""
        return self._learning.not_learned

    @property
    def recovering(self) -> bool:
        """Whether a recovery is running (and the input is fresh: it is not one when stale)."""
        return bool(self.stabilizer is not None and self.stabilizer.recovering
                    and self.last.kind is not Kind.STOP)

    @property
    def nominal_ns(self) -> int | None:
        """When the last accepted nominal command came (``now_ns`` of ``on_nominal``), or None."""
        return self._in.nominal_ns

    @property
    def decision(self) -> Decision | None:
        """The decision behind the current output; None while stopped for an input problem."""
        if self.last.kind is Kind.STOP and self.last.stop_kind in _FORGETTING_STOPS:
            return None
        step = self._last_step
        return step.decision if step is not None else None


class Arbiter(ArbiterReadings):
    """The input state machine and the decision -> command rule (see the module docstring)."""

    def __init__(self, config: ArbiterConfig | None = None,
                 stabilizer: Stabilizer | None = None, *, shortcut: bool = True) -> None:
        """Start inactive, enabled, not learning, with no input.

        ``shortcut``: repeat the last safe step's command for a state that stays safe while
        nothing else changed (the ``state`` trigger's common step; docs/arbiter.md). It gives
        the same commands as the whole rule; False runs the whole rule on every state (the
        reference the equivalence tests compare it with).
        """
        self.config = config or ArbiterConfig()
        self.stabilizer = stabilizer
        self.active, self.enabled = False, True
        self.status = 'unconfigured: not configured yet'
        self._learning = LearningStep()
        self._pairing = Pairing()
        self._in = LatestInputs()
        self.rejected, self.last_rejection, self.nudges = 0, '', 0  # counters (diagnostics)
        self.recoveries = {'started': 0, 'ended': 0, 'aborted': 0}
        self.last_recovery_time: int | None = None
        self.last: Command = Command(Kind.STOP, self.config.stop_action, self.status,
                                     stop_kind='inactive')
        self._handoff = StabilizerHandoff()
        self._commands = _CommandTable()
        self._stop_kind = ''
        self._carry: tuple[Event, ...] = ()  # events waiting for the next published command
        self._lockstep_ns = 0
        self._stamps = InputStamps()
        self._shortcut = shortcut
        self._repeat = SafeRepeat()
        self.reset_inputs()

    def reset_inputs(self) -> None:
        """Forget every input (activation, configuration): stop until fresh input arrives."""
        self._repeat.command = None
        self._in.reset()
        self._pairing.reset()
        self._learning.forget()
        self._last_step: Command | None = None
        self._stamps.reset()

    def reset(self) -> None:
        """A new episode: forget the inputs and the running recovery; learned knowledge stays."""
        self.reset_inputs()
        if self.stabilizer is not None:
            self.stabilizer.reset()

    def step(self, state: Any, nominal: int | None = None, payload: Any = None) -> Command:
        """One lock-step control step (simulations, experiments): a nominal and a state arrive.

        Time advances 1 ms per step, so input is never stale; needs the ``paired`` or
        ``state`` trigger. ``nominal`` is the nominal's action (None: no action's command),
        ``payload`` what passing it through publishes (default: ``nominal``). The returned
        command's ``action`` is the action the robot executes (None: the stop or hold
        command is no action's, e.g. stay in place).

        Raises:
            ConfigError: with the ``timer`` trigger.

        """
        if self.config.trigger == 'timer':
            raise ConfigError('Arbiter.step needs the paired or state trigger')
        self._lockstep_ns += 1_000_000
        now = self._lockstep_ns
        self.on_nominal(now, nominal, payload=nominal if payload is None else payload)
        command = self.on_state(now, np.asarray(state, dtype=np.float64))
        if command is None:  # the pair is complete: cannot happen
            raise RuntimeError('a lock-step control step without a command')
        return command

    def set_config(self, config: ArbiterConfig) -> None:
        """Apply new parameters (timeouts, between_nudges, ...); the trigger may change too."""
        if config.trigger != self.config.trigger:
            self._pairing.owed = 0
        self.config = config
        self._repeat.command = None

    def set_stabilizer(self, stabilizer: Stabilizer | None) -> None:
        """Use another stabilizer: at once when none runs a recovery, else once it ends."""
        self._repeat.command = None
        self.stabilizer = self._handoff.offer(self.stabilizer, stabilizer)

    def set_active(self, active: bool, status: str) -> None:
        """Start (True) or stop supervising; ``status`` says why, for the stop reason."""
        self._repeat.command = None
        self.status = status
        if active and not self.active:
            self.reset_inputs()
            if self.stabilizer is not None:
                self.stabilizer.reset()
        self.active = active and self.stabilizer is not None
        if not self.active:
            self._stop_kind = ''  # the next stop reports the new status

    def set_enabled(self, enabled: bool) -> None:
        """Enable supervision (False: pass the nominal through whatever the state)."""
        self._repeat.command = None
        if enabled and not self.enabled and self.stabilizer is not None:
            self.stabilizer.reset()
        self.enabled = enabled

    def set_learning(self, learning: bool) -> None:
        """Turn learning on or off; a transition spanning the change is not learned."""
        self._repeat.command = None
        self._learning.set_learning(learning)

    def _validate(self, what: str, error: str, stamp_ns: int | None, clock_ns: int | None,
                  events: list[Event]) -> str:
        config = self.config
        reason, jump = self._stamps.check(what, error, stamp_ns, clock_ns,
                                          config.max_stamp_ahead_ns, config.stamp_jump_ns)
        if jump:
            events.append(Event('clock_jump', jump))
        return reason

    def _rejected(self, now_ns: int, what: str, reason: str,
                  events: list[Event]) -> Command | None:
        self.rejected += 1
        self.last_rejection = reason
        events.append(Event('rejected', reason))
        trigger = self.config.trigger
        if trigger == 'timer':
            self._carry += tuple(events)
            return None
        self._pairing.rejected(what, trigger)  # the stop command answers the broken pair
        return self._decide(now_ns, tuple(events))

    def on_state(self, now_ns: int, state: FloatArray | None, *, error: str = '',
                 stamp_ns: int | None = None, clock_ns: int | None = None) -> Command | None:
        """Take a state (or the reason it could not be read); return the command due now."""
        repeat = self._repeat
        if (repeat.command is not None and stamp_ns is None and clock_ns is None and not error
                and self.active and self.enabled and repeat.take(
                    now_ns, state, self.stabilizer, self.config, self._in, self._pairing,
                    self._learning)):
            return repeat.command  # type: ignore[no-any-return]
        events: list[Event] = []
        if not error and state is None:
            error = 'no state value'
        reason = self._validate('state', error, stamp_ns, clock_ns, events)
        if reason:
            self._in.state_bad = reason
            return self._rejected(now_ns, 'state', reason, events)
        self._in.state = state
        self._in.state_ns = now_ns
        self._in.state_bad = ''
        if self._pairing.state_arrived(self.config.trigger):
            command = self._decide(now_ns, tuple(events))
            decision = command.decision
            # A safe step's command (so active, enabled, not recovering, nothing pending)
            if (self._shortcut and self.config.trigger == 'state'
                    and command.kind is Kind.NOMINAL and not command.events
                    and decision is not None and decision.mode is Mode.SAFE
                    and self.stabilizer is not None and not self._learning.learning):
                self._repeat.offer(command, self.stabilizer, self.config)
            return command
        self._carry += tuple(events)
        return None

    def on_nominal(self, now_ns: int, action: int | None, *, error: str = '',
                   payload: Any = None, stamp_ns: int | None = None,
                   clock_ns: int | None = None) -> Command | None:
        """Take a nominal command (or why it was refused); return the command due now."""
        repeat = self._repeat
        if repeat.command is not None and (error or stamp_ns is not None
                                           or clock_ns is not None
                                           or not repeat.same_nominal(action, payload)):
            repeat.command = None
        events: list[Event] = []
        reason = self._validate('nominal', error, stamp_ns, clock_ns, events)
        if reason:
            self._in.nominal_bad = reason
            return self._rejected(now_ns, 'nominal', reason, events)
        self._in.nominal_action = action
        self._in.nominal_payload = payload
        self._in.nominal_ns = now_ns
        self._in.nominal_bad = ''
        if self._pairing.nominal_arrived(self.config.trigger):
            return self._decide(now_ns, tuple(events))
        self._carry += tuple(events)
        return None

    def tick(self, now_ns: int) -> Command | None:
        """The control timer: the command for the timer trigger, else the watchdog's stop."""
        if self.config.trigger == 'timer':
            return self._decide(now_ns, ())
        problem = self.input_problem(now_ns)
        if problem is None:
            return None
        if problem[0] == 'no nominal' and self._in.awaits_first_nominal(
                now_ns, self.config.nominal_timeout_ns):
            return None
        return self._decide(now_ns, ())

    def input_problem(self, now_ns: int) -> tuple[str, str] | None:
        """Return ``(stop kind, reason)`` when the input forbids supervising now, else None.

        The one staleness rule: the decision and the watchdog both use it.
        """
        if not self.active or self.stabilizer is None:
            return 'inactive', self.status
        config = self.config
        return self._in.problem(now_ns, config.state_timeout_ns, config.nominal_timeout_ns)

    def _decide(self, now_ns: int, events: tuple[Event, ...]) -> Command:
        """Return the command of this moment; never raise."""
        self._repeat.command = None
        if self._carry:
            events = self._carry + events
            self._carry = ()
        try:
            command = self._rule(now_ns, list(events))
        except Exception as exc:  # noqa: BLE001 -- a bug must still end in the stop command
            command = self._stop('error', f'internal error: {exc!r}', list(events),
                                 input_problem=True)
        if not (command.kind is Kind.STOP and command.stop_kind in _FORGETTING_STOPS):
            self._learning.published(command.action, command.step)  # (_stop forgot the step)
        self.last = command
        return command

    def _stop(self, kind: str, reason: str, events: list[Event], *, input_problem: bool,
              decision: Decision | None = None, step: bool = False) -> Command:
        if kind != self._stop_kind:
            self._stop_kind = kind
            events.append(Event('stop', reason))
        if input_problem:
            self._learning.forget()
            self._last_step = None
        return Command(Kind.STOP, self.config.stop_action, reason, tuple(events),
                       stop_kind=kind, decision=decision, step=step)

    def _nominal(self, reason: str, events: list[Event], decision: Decision | None = None,
                 step: bool = False) -> Command:
        return Command(Kind.NOMINAL, self._in.nominal_action, reason, tuple(events),
                       payload=self._in.nominal_payload, decision=decision, step=step)

    def _rule(self, now_ns: int, events: list[Event]) -> Command:
        problem = self.input_problem(now_ns)
        if problem is not None:
            return self._stop(problem[0], problem[1], events, input_problem=True)
        if not self._pairing.state_new:
            # Between fresh states a command repeats the last control step's; the stabilizer
            # advances one control step per fresh state.
            last = self._last_step
            if last is None:
                return self._stop('no state', 'waiting for a fresh state', events,
                                  input_problem=True)
            if last.kind is Kind.NOMINAL:
                return self._nominal(last.reason, events)
            if last.kind is Kind.STOP:
                return self._stop(last.stop_kind, last.reason, events, input_problem=False)
            self._stop_kind = ''
            return replace(last, events=tuple(events), decision=None, step=False)
        command = self._step(events)
        self._last_step = command
        return command

    def _step(self, events: list[Event]) -> Command:
        """Consume the fresh state (and, paired, its nominal): one control step."""
        self._pairing.consume()
        state = self._in.state
        stabilizer = self.stabilizer
        if state is None or stabilizer is None:  # input_problem rules both out
            raise RuntimeError('a control step without a state or a stabilizer')
        for verdict in self._learning.fresh_state(stabilizer, state):
            events.append(fault_event(stabilizer, verdict))
        if not self.enabled:
            self._stop_kind = ''
            return self._nominal('disabled: nominal passed through', events, step=True)
        decision = stabilizer.step(state, self._in.nominal_action)
        for ev in decision.events:
            self.recoveries[ev.kind] = self.recoveries.get(ev.kind, 0) + 1
            if ev.kind == 'ended':
                self.last_recovery_time = ev.steps
            events.append(Event(ev.kind, ev.reason, ev.extent, ev.steps, ev.nudges,
                                decision.target))
        mode = decision.mode
        if mode is Mode.STOP:
            kind = 'illegitimate' if not decision.legitimate else 'no recovery'
            return self._stop(kind, decision.reason, events, input_problem=False,
                              decision=decision, step=True)
        self._stop_kind = ''
        if mode is Mode.SAFE:
            self.stabilizer = self._handoff.between_recoveries(stabilizer,
                                                               self._learning.learned > 0)
        elif mode is Mode.NUDGE and decision.action is not None:
            self.nudges += 1
        return self._commands.command(decision, self.config, self._in, tuple(events))

    def flush_refresh(self) -> None:
        """Fold learned targets into the index now unless a recovery runs (e.g. before saving)."""
        if self.stabilizer is not None:
            self._handoff.fold_targets(self.stabilizer)
