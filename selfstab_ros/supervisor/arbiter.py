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
A learning step is one control step: with learning on, the transition (state, action, next
state) is recorded when a fresh state is consumed and every command published since the
previous fresh state was the same configured action (a nudge, a nominal that is an action, the
hold or stop command when it equals an action); steps after an input problem are not learned.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.core.stabilizer import Decision, Mode, RecoveryEvent, Stabilizer

FloatArray = NDArray[np.float64]

TRIGGERS = ('timer', 'state', 'paired')
BETWEEN_NUDGES = ('hold', 'nominal')
#: the categories of a stop command (``Command.stop_kind``)
INPUT_STOPS = ('inactive', 'bad state', 'bad nominal', 'no state', 'stale state', 'no nominal',
               'stale nominal')
DECISION_STOPS = ('illegitimate', 'no recovery', 'error')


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
    (stamps re-anchored), or a recovery event ``started`` / ``ended`` / ``aborted``.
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


class _StampGuard:
    """Order of one input's header stamps, with clock-jump re-anchoring."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.last: int | None = None

    def check(self, stamp: int, clock_ns: int | None,
              config: ArbiterConfig) -> tuple[str, str]:
        """Return ``(rejection reason, jump warning)``; both '' for a stamp in order."""
        if clock_ns is not None and clock_ns > 0 and stamp > clock_ns + config.max_stamp_ahead_ns:
            return (f'{self.what} stamp {stamp / 1e9:.9f} s is {(stamp - clock_ns) / 1e9:.3f} s '
                    f'ahead of the node clock (limit {config.max_stamp_ahead_ns / 1e9:g} s)', '')
        if self.last is not None and stamp < self.last:
            if self.last - stamp >= config.stamp_jump_ns:
                return '', (f'{self.what} stamps jumped back {(self.last - stamp) / 1e9:.3f} s '
                            '(sim restart or bag loop?): re-anchored')
            return (f'{self.what} out of order: stamp {stamp / 1e9:.9f} s is older than the '
                    f'last accepted {self.last / 1e9:.9f} s'), ''
        return '', ''


class Arbiter:
    """The input state machine and the decision -> command rule (see the module docstring)."""

    def __init__(self, config: ArbiterConfig | None = None,
                 stabilizer: Stabilizer | None = None) -> None:
        """Start inactive, enabled, not learning, with no input."""
        self.config = config or ArbiterConfig()
        self.stabilizer = stabilizer
        self.active = False
        self.status = 'unconfigured: not configured yet'
        self.enabled = True
        self.learning = False
        # counters (diagnostics)
        self.rejected = 0
        self.last_rejection = ''
        self.nudges = 0
        self.recoveries = {'started': 0, 'ended': 0, 'aborted': 0}
        self.last_recovery_time: int | None = None
        self.learned = 0
        self.not_learned = 0
        self.clock_jumps = 0
        self.last: Command = Command(Kind.STOP, self.config.stop_action, self.status,
                                     stop_kind='inactive')
        self._pending_stabilizer: Stabilizer | None = None
        self._stop_kind = ''
        self._last_clock: int | None = None
        self._carry: tuple[Event, ...] = ()  # events waiting for the next published command
        self._lockstep_ns = 0
        self._state_stamps = _StampGuard('state')
        self._nominal_stamps = _StampGuard('nominal')
        self.reset_inputs()

    # --- configuration and lifecycle ----------------------------------------------------

    def reset_inputs(self) -> None:
        """Forget every input (activation, configuration): stop until fresh input arrives."""
        self._state: FloatArray | None = None
        self._state_ns: int | None = None
        self._state_new = False
        self._state_bad = ''
        self._nominal_action: int | None = None
        self._nominal_payload: Any = None
        self._nominal_ns: int | None = None
        self._nominal_new = False
        self._nominal_bad = ''
        # paired: nominals owed to rejected states (the policy answers those too); ``_lead``
        # is which half came first in the last completed pair ('state': the lock-step
        # protocol, state k then the policy's nominal k, until a pair shows otherwise)
        self._owed = 0
        self._lead = 'state'
        self._prev_state: FloatArray | None = None
        self._step_action: int | None = None
        self._last_step: Command | None = None
        self._state_stamps.last = None
        self._nominal_stamps.last = None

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
            self._owed = 0
        self.config = config

    def set_stabilizer(self, stabilizer: Stabilizer | None) -> None:
        """Use another stabilizer: at once when none runs a recovery, else once it ends."""
        if self.stabilizer is None or stabilizer is None or not self.stabilizer.recovering:
            self.stabilizer = stabilizer
            self._pending_stabilizer = None
        else:
            self._pending_stabilizer = stabilizer

    def set_active(self, active: bool, status: str) -> None:
        """Start (True) or stop supervising; ``status`` says why, for the stop reason."""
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
        if enabled and not self.enabled and self.stabilizer is not None:
            self.stabilizer.reset()
        self.enabled = enabled

    def set_learning(self, learning: bool) -> None:
        """Turn learning on or off; a transition spanning the change is not learned."""
        if learning != self.learning:
            self._prev_state = None
            self._step_action = None
        self.learning = learning

    # --- inputs ------------------------------------------------------------------------

    def _clock(self, clock_ns: int | None, events: list[Event]) -> None:
        """Notice a node clock that went back (sim restart): re-anchor both stamp guards."""
        if clock_ns is None or clock_ns <= 0:
            return
        last = self._last_clock
        if last is not None and last - clock_ns >= self.config.stamp_jump_ns:
            self._state_stamps.last = None
            self._nominal_stamps.last = None
            self.clock_jumps += 1
            events.append(Event('clock_jump', f'node clock jumped back '
                                f'{(last - clock_ns) / 1e9:.3f} s: stamps re-anchored'))
        self._last_clock = clock_ns

    def _validate(self, guard: _StampGuard, error: str, stamp_ns: int | None,
                  clock_ns: int | None, events: list[Event]) -> str:
        self._clock(clock_ns, events)
        if error:
            return f'{guard.what} rejected: {error}'
        if stamp_ns is None:
            return ''
        reason, jump = guard.check(int(stamp_ns), clock_ns, self.config)
        if reason:
            return f'{guard.what} rejected: {reason}'
        if jump:
            self.clock_jumps += 1
            events.append(Event('clock_jump', jump))
        guard.last = int(stamp_ns)
        return ''

    def _rejected(self, now_ns: int, what: str, reason: str,
                  events: list[Event]) -> Command | None:
        self.rejected += 1
        self.last_rejection = reason
        events.append(Event('rejected', reason))
        if self.config.trigger == 'timer':
            self._carry += tuple(events)
            return None
        # The stop command answers the broken pair: neither half may pair with later input.
        # Paired, in a stream where states come first, a state rejected before its nominal
        # still owns that nominal (the policy answers every state): the next nominal pairs with
        # nothing, else every later pair would be off by one. A rejected nominal is first such
        # an owed one (a pending state then waits for its own). A pending state is replaced by
        # the next, so a rejected nominal owns no state.
        if self.config.trigger == 'paired':
            if what == 'nominal' and self._owed:
                self._owed -= 1
                return self._decide(now_ns, tuple(events))
            if what == 'state' and not self._nominal_new and self._lead == 'state':
                self._owed += 1
        self._state_new = False
        self._nominal_new = False
        return self._decide(now_ns, tuple(events))

    def on_state(self, now_ns: int, state: FloatArray | None, *, error: str = '',
                 stamp_ns: int | None = None, clock_ns: int | None = None) -> Command | None:
        """Take a state (or the reason it could not be read); return the command due now."""
        events: list[Event] = []
        if not error and state is None:
            error = 'no state value'
        reason = self._validate(self._state_stamps, error, stamp_ns, clock_ns, events)
        if reason:
            self._state_bad = reason
            return self._rejected(now_ns, 'state', reason, events)
        self._state = state
        self._state_ns = now_ns
        self._state_bad = ''
        trigger = self.config.trigger
        self._state_new = True
        if trigger == 'paired' and self._nominal_new:
            self._lead = 'nominal'
        if trigger == 'state' or (trigger == 'paired' and self._nominal_new):
            return self._decide(now_ns, tuple(events))
        self._carry += tuple(events)
        return None

    def on_nominal(self, now_ns: int, action: int | None, *, error: str = '',
                   payload: Any = None, stamp_ns: int | None = None,
                   clock_ns: int | None = None) -> Command | None:
        """Take a nominal command (or why it was refused); return the command due now."""
        events: list[Event] = []
        reason = self._validate(self._nominal_stamps, error, stamp_ns, clock_ns, events)
        if reason:
            self._nominal_bad = reason
            return self._rejected(now_ns, 'nominal', reason, events)
        self._nominal_action = action
        self._nominal_payload = payload
        self._nominal_ns = now_ns
        self._nominal_bad = ''
        if self.config.trigger == 'paired' and self._owed:
            # the answer to a rejected state (its stop was published): it pairs with nothing
            self._owed -= 1
            self._carry += tuple(events)
            return None
        self._nominal_new = True
        if self.config.trigger == 'paired' and self._state_new:
            self._lead = 'state'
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
        if (problem[0] == 'no nominal' and self._state_ns is not None
                and now_ns - self._state_ns <= self.config.nominal_timeout_ns):
            # A state waiting for its first nominal gets nominal_timeout to be paired: a stop at
            # once would answer it in a lock-step simulation before the policy could.
            return None
        return self._decide(now_ns, ())

    # --- the rule ----------------------------------------------------------------------

    def input_problem(self, now_ns: int) -> tuple[str, str] | None:
        """Return ``(stop kind, reason)`` when the input forbids supervising now, else None.

        The one staleness rule: the decision and the watchdog both use it.
        """
        if not self.active or self.stabilizer is None:
            return 'inactive', self.status
        if self._state_bad:
            return 'bad state', self._state_bad
        if self._nominal_bad:
            return 'bad nominal', self._nominal_bad
        if self._state_ns is None:
            return 'no state', 'no state received yet'
        age = now_ns - self._state_ns
        if age > self.config.state_timeout_ns:
            return 'stale state', f'stale state: none for {age / 1e9:.3f} s'
        if self._nominal_ns is None:
            return 'no nominal', 'no nominal command received yet'
        age = now_ns - self._nominal_ns
        if age > self.config.nominal_timeout_ns:
            return 'stale nominal', f'stale nominal command: none for {age / 1e9:.3f} s'
        return None

    def _decide(self, now_ns: int, events: tuple[Event, ...]) -> Command:
        """Return the command of this moment; never raise."""
        events = self._carry + events
        self._carry = ()
        try:
            command = self._rule(now_ns, list(events))
        except Exception as exc:  # noqa: BLE001 -- a bug must still end in the stop command
            command = self._stop('error', f'internal error: {exc!r}', list(events),
                                 input_problem=True)
        self._track_learning_action(command)
        self.last = command
        return command

    def _stop(self, kind: str, reason: str, events: list[Event], *, input_problem: bool,
              decision: Decision | None = None, step: bool = False) -> Command:
        if kind != self._stop_kind:
            self._stop_kind = kind
            events.append(Event('stop', reason))
        if input_problem:
            self._prev_state = None
            self._step_action = None
            self._last_step = None
        return Command(Kind.STOP, self.config.stop_action, reason, tuple(events),
                       stop_kind=kind, decision=decision, step=step)

    def _nominal(self, reason: str, events: list[Event], decision: Decision | None = None,
                 step: bool = False) -> Command:
        return Command(Kind.NOMINAL, self._nominal_action, reason, tuple(events),
                       payload=self._nominal_payload, decision=decision, step=step)

    def _rule(self, now_ns: int, events: list[Event]) -> Command:
        problem = self.input_problem(now_ns)
        if problem is not None:
            return self._stop(problem[0], problem[1], events, input_problem=True)
        if not self._state_new:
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
        self._state_new = False
        self._nominal_new = False
        state = self._state
        stabilizer = self.stabilizer
        if state is None or stabilizer is None:  # input_problem rules both out
            raise RuntimeError('a control step without a state or a stabilizer')
        if self.learning and self._prev_state is not None and self._step_action is not None:
            try:
                stabilizer.learn(self._prev_state, int(self._step_action), state)
                self.learned += 1
            except SelfStabError:
                self.not_learned += 1
        self._prev_state = state
        if not self.enabled:
            self._stop_kind = ''
            return self._nominal('disabled: nominal passed through', events, step=True)
        decision = stabilizer.step(state, self._nominal_action)
        for ev in decision.events:
            self._count(ev)
            events.append(Event(ev.kind, ev.reason, ev.extent, ev.steps, ev.nudges,
                                decision.target))
        mode = decision.mode
        if mode is Mode.STOP:
            kind = 'illegitimate' if not decision.legitimate else 'no recovery'
            return self._stop(kind, decision.reason, events, input_problem=False,
                              decision=decision, step=True)
        self._stop_kind = ''
        if mode is Mode.SAFE:
            self._between_recoveries()
            return self._nominal('safe: Z holds', events, decision, True)
        if mode is Mode.NOMINAL:  # minimal intervention: the strategy kept the nominal
            return self._nominal(f'recovering, {decision.reason}', events, decision, True)
        if mode is Mode.NUDGE and decision.action is not None:
            self.nudges += 1
            return Command(Kind.ACTION, int(decision.action), 'stabilizing nudge',
                           tuple(events), decision=decision, step=True)
        if self.config.between_nudges == 'nominal':
            return self._nominal(f'recovering, {decision.reason or "between nudges"}: '
                                 'nominal', events, decision, True)
        return Command(Kind.HOLD, self.config.hold_action,
                       f'recovering, {decision.reason or "between nudges"}: hold',
                       tuple(events), decision=decision, step=True)

    def _count(self, event: RecoveryEvent) -> None:
        self.recoveries[event.kind] = self.recoveries.get(event.kind, 0) + 1
        if event.kind == 'ended':
            self.last_recovery_time = event.steps

    def _between_recoveries(self) -> None:
        """Apply a pending stabilizer, or refresh learned targets, while no recovery runs."""
        if self.stabilizer is not None and self.stabilizer.recovering:
            return  # inside Z during the exit hysteresis: the recovery still runs
        if self._pending_stabilizer is not None:
            self.stabilizer = self._pending_stabilizer
            self._pending_stabilizer = None
            return
        if self.learned and self.stabilizer is not None:
            # Learned targets wait in the index's linear tail; fold them into the KD-tree
            # while no recovery runs (amortised: it rebuilds only when the tail has grown).
            self.stabilizer.maintain()

    def _track_learning_action(self, command: Command) -> None:
        """Keep the action of the current learning step (None once commands were mixed)."""
        if command.kind is Kind.STOP and command.stop_kind in INPUT_STOPS + ('error',):
            return  # _stop already forgot the step
        if command.step:
            self._step_action = command.action
        elif command.action != self._step_action:
            self._step_action = None

    # --- status ------------------------------------------------------------------------

    @property
    def recovering(self) -> bool:
        """Whether a recovery is running (and the input is fresh: it is not one when stale)."""
        return bool(self.stabilizer is not None and self.stabilizer.recovering
                    and self.last.kind is not Kind.STOP)

    @property
    def decision(self) -> Decision | None:
        """The decision behind the current output; None while stopped for an input problem."""
        if self.last.kind is Kind.STOP and self.last.stop_kind in INPUT_STOPS + ('error',):
            return None
        step = self._last_step
        return step.decision if step is not None else None

    def flush_refresh(self) -> None:
        """Fold learned targets into the index now unless a recovery runs (e.g. before saving)."""
        if self.stabilizer is not None and not self.stabilizer.recovering:
            self.stabilizer.maintain()
