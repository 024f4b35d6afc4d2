"""Two pieces of the :class:`~selfstab_ros.supervisor.arbiter.Arbiter`, pure and small.

* :class:`Pairing`: which inputs are fresh (not yet consumed by a control step) and, with the
  ``paired`` trigger, which state each nominal answers (docs/arbiter.md, pairing);
* :class:`LearningStep`: the learning-step tracker: a transition (state, action, next state)
  is learned when a fresh state is consumed and every command published since the previous
  fresh state was the same configured action; the same transition is shown to a stabilizer
  whose strategy judges transitions (a fault detector), learning on or off;
* :class:`SafeRepeat`: the safe-state shortcut, the last safe step's command while a state
  that stays safe may get it without the whole rule (docs/arbiter.md).

The arbiter owns one of each; they keep no reference back to it.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from selfstab_ros.core.errors import SelfStabError

if TYPE_CHECKING:
    from selfstab_ros.core.faults import FaultEvent
    from selfstab_ros.core.stabilizer import Stabilizer


class Pairing:
    """Fresh inputs, and the paired trigger's nominals owed to rejected states.

    Attributes:
        state_new: a fresh state waits for its control step.
        nominal_new: a fresh nominal waits for its control step (paired: for its state).
        owed: paired: nominals owed to rejected states (the policy answers those too); the
            next such nominals pair with nothing.
        lead: which half came first in the last completed pair (``state``: the lock-step
            protocol, state k then the policy's nominal k, until a pair shows otherwise).

    """

    __slots__ = ('state_new', 'nominal_new', 'owed', 'lead')

    def __init__(self) -> None:
        """Start with no fresh input and nothing owed."""
        self.state_new = False
        self.nominal_new = False
        self.owed = 0
        self.lead = 'state'

    def reset(self) -> None:
        """Forget every input (activation, configuration)."""
        self.state_new = False
        self.nominal_new = False
        self.owed = 0
        self.lead = 'state'

    def consume(self) -> None:
        """A control step consumed the fresh state (and, paired, its nominal)."""
        self.state_new = False
        self.nominal_new = False

    def state_arrived(self, trigger: str) -> bool:
        """An accepted state: return whether it completes a control step's input now."""
        self.state_new = True
        if trigger == 'paired':
            if self.nominal_new:
                self.lead = 'nominal'
                return True
            return False
        return trigger == 'state'

    def nominal_arrived(self, trigger: str) -> bool:
        """An accepted nominal: return whether it completes a pair (paired trigger only).

        Paired, the nominal answering a rejected state (its stop was published) pairs with
        nothing and is only kept as the latest nominal.
        """
        if trigger != 'paired':
            self.nominal_new = True
            return False
        if self.owed:
            self.owed -= 1
            return False
        self.nominal_new = True
        if self.state_new:
            self.lead = 'state'
            return True
        return False

    def rejected(self, what: str, trigger: str) -> None:
        """A ``state`` or ``nominal`` was rejected; its stop command answers the broken pair.

        Neither half may pair with later input. Paired, in a stream where states come first,
        a state rejected before its nominal still owns that nominal (the policy answers every
        state): the next nominal pairs with nothing, else every later pair would be off by
        one. A rejected nominal is first such an owed one (a pending state then waits for its
        own). A pending state is replaced by the next, so a rejected nominal owns no state.
        """
        if trigger == 'paired':
            if what == 'nominal' and self.owed:
                self.owed -= 1
                return
            if what == 'state' and not self.nominal_new and self.lead == 'state':
                self.owed += 1
        self.state_new = False
        self.nominal_new = False


class LearningStep:
    """The learning-step tracker: which transition a fresh state completes, if any.

    Attributes:
        learning: whether transitions are learned.
        learned: transitions learned so far.
        not_learned: transitions the model refused (a malformed state, an unknown action).
        prev_state: the state of the running step (None: no step to complete).
        action: the action every command of the running step was (None: none, or mixed).

    """

    __slots__ = ('learning', 'learned', 'not_learned', 'prev_state', 'action')

    def __init__(self) -> None:
        """Start not learning, with no step running."""
        self.learning = False
        self.learned = 0
        self.not_learned = 0
        self.prev_state: Any = None
        self.action: int | None = None

    def forget(self) -> None:
        """Drop the running step (an input problem, or learning switched)."""
        self.prev_state = None
        self.action = None

    def set_learning(self, learning: bool) -> None:
        """Turn learning on or off; a transition spanning the change is not learned."""
        if learning != self.learning:
            self.prev_state = None
            self.action = None
        self.learning = learning

    def fresh_state(self, stabilizer: Stabilizer, state: Any) -> tuple[FaultEvent, ...]:
        """A fresh state is consumed: learn the step it completes; it starts the next one.

        Returns the fault verdicts the completed step changed (a stabilizer that witnesses
        transitions judges it whether learning is on or not).
        """
        verdicts: tuple[FaultEvent, ...] = ()
        if self.prev_state is not None and self.action is not None:
            if self.learning:
                try:
                    stabilizer.learn(self.prev_state, int(self.action), state)
                    self.learned += 1
                except SelfStabError:
                    self.not_learned += 1
            if stabilizer.witnesses:
                verdicts = stabilizer.witness(self.prev_state, int(self.action), state)
        self.prev_state = state
        return verdicts

    def published(self, action: int | None, step: bool) -> None:
        """A command was published: ``action`` its action, ``step`` whether it was a step's.

        A control step's command sets the step's action; a later one that differs leaves the
        step with no single action (it is then not learned).
        """
        if step:
            self.action = action
        elif action != self.action:
            self.action = None


class StampGuard:
    """Order of one input's header stamps, with clock-jump re-anchoring."""

    __slots__ = ('what', 'last')

    def __init__(self, what: str) -> None:
        """Guard the stamps of input ``what`` (``state`` or ``nominal``)."""
        self.what = what
        self.last: int | None = None

    def check(self, stamp: int, clock_ns: int | None, ahead_ns: int,
              jump_ns: int) -> tuple[str, str]:
        """Return ``(rejection reason, jump warning)``; both '' for a stamp in order."""
        if clock_ns is not None and clock_ns > 0 and stamp > clock_ns + ahead_ns:
            return (f'{self.what} stamp {stamp / 1e9:.9f} s is {(stamp - clock_ns) / 1e9:.3f} s '
                    f'ahead of the node clock (limit {ahead_ns / 1e9:g} s)', '')
        if self.last is not None and stamp < self.last:
            if self.last - stamp >= jump_ns:
                return '', (f'{self.what} stamps jumped back {(self.last - stamp) / 1e9:.3f} s '
                            '(sim restart or bag loop?): re-anchored')
            return (f'{self.what} out of order: stamp {stamp / 1e9:.9f} s is older than the '
                    f'last accepted {self.last / 1e9:.9f} s'), ''
        return '', ''


class InputStamps:
    """Validation of both inputs' stamps against each other and the node clock.

    Attributes:
        clock_jumps: how many times stamps were re-anchored (a stamp or the node clock went
            back by the jump threshold or more).

    """

    __slots__ = ('guards', 'last_clock', 'clock_jumps')

    def __init__(self) -> None:
        """Start with no stamp seen."""
        self.guards = {'state': StampGuard('state'), 'nominal': StampGuard('nominal')}
        self.last_clock: int | None = None
        self.clock_jumps = 0

    def reset(self) -> None:
        """Forget the last accepted stamps (the node clock's last reading stays)."""
        for guard in self.guards.values():
            guard.last = None

    def check(self, what: str, error: str, stamp_ns: int | None, clock_ns: int | None,
              ahead_ns: int, jump_ns: int) -> tuple[str, str]:
        """Validate one input of kind ``what``: return ``(rejection reason, jump warning)``.

        ``error`` is why the input could not be read ('' when it could); ``stamp_ns`` its
        header stamp (None: not checked), ``clock_ns`` the node clock at arrival. A node
        clock that went back by ``jump_ns`` or more (a sim restart) re-anchors both guards.
        """
        warning = ''
        if clock_ns is not None and clock_ns > 0:
            last = self.last_clock
            if last is not None and last - clock_ns >= jump_ns:
                self.reset()
                self.clock_jumps += 1
                warning = (f'node clock jumped back {(last - clock_ns) / 1e9:.3f} s: stamps '
                           're-anchored')
            self.last_clock = clock_ns
        guard = self.guards[what]
        if error:
            return f'{what} rejected: {error}', warning
        if stamp_ns is None:
            return '', warning
        reason, jump = guard.check(int(stamp_ns), clock_ns, ahead_ns, jump_ns)
        if reason:
            return f'{what} rejected: {reason}', warning
        if jump:
            self.clock_jumps += 1
            warning = jump
        guard.last = int(stamp_ns)
        return '', warning


class LatestInputs:
    """The latest accepted state and nominal, when they arrived, and why the last was refused.

    Attributes:
        state: the latest accepted state (None: none since the last reset).
        state_ns: its arrival time (the arbiter's monotonic clock).
        state_bad: why the latest state was rejected ('' when it was accepted).
        nominal_action: the latest accepted nominal's action (None: no configured action).
        nominal_payload: what passing that nominal through publishes.
        nominal_ns: its arrival time.
        nominal_bad: why the latest nominal was rejected.

    """

    __slots__ = ('state', 'state_ns', 'state_bad', 'nominal_action', 'nominal_payload',
                 'nominal_ns', 'nominal_bad')

    def __init__(self) -> None:
        """Start with no input."""
        self.reset()

    def reset(self) -> None:
        """Forget every input."""
        self.state: Any = None
        self.state_ns: int | None = None
        self.state_bad = ''
        self.nominal_action: int | None = None
        self.nominal_payload: Any = None
        self.nominal_ns: int | None = None
        self.nominal_bad = ''

    def awaits_first_nominal(self, now_ns: int, nominal_timeout_ns: int) -> bool:
        """Whether a fresh state still waits for the first nominal (within its timeout).

        A state waiting for its first nominal gets ``nominal_timeout`` to be paired: a stop
        at once would answer it in a lock-step simulation before the policy could.
        """
        return self.state_ns is not None and now_ns - self.state_ns <= nominal_timeout_ns

    def problem(self, now_ns: int, state_timeout_ns: int,
                nominal_timeout_ns: int) -> tuple[str, str] | None:
        """Return ``(stop kind, reason)`` when the inputs forbid supervising now, else None."""
        if self.state_bad:
            return 'bad state', self.state_bad
        if self.nominal_bad:
            return 'bad nominal', self.nominal_bad
        if self.state_ns is None:
            return 'no state', 'no state received yet'
        age = now_ns - self.state_ns
        if age > state_timeout_ns:
            return 'stale state', f'stale state: none for {age / 1e9:.3f} s'
        if self.nominal_ns is None:
            return 'no nominal', 'no nominal command received yet'
        age = now_ns - self.nominal_ns
        if age > nominal_timeout_ns:
            return 'stale nominal', f'stale nominal command: none for {age / 1e9:.3f} s'
        return None


class StabilizerHandoff:
    """A new stabilizer waits for the running recovery to end; targets fold in between.

    Attributes:
        pending: the stabilizer that replaces the current one once no recovery runs.

    """

    __slots__ = ('pending',)

    def __init__(self) -> None:
        """Start with no stabilizer waiting."""
        self.pending: Stabilizer | None = None

    def offer(self, current: Stabilizer | None,
              new: Stabilizer | None) -> Stabilizer | None:
        """Return the stabilizer to use now: ``new`` unless ``current`` runs a recovery."""
        if current is None or new is None or not current.recovering:
            self.pending = None
            return new
        self.pending = new
        return current

    def between_recoveries(self, current: Stabilizer, learned: bool) -> Stabilizer:
        """A safe step: return the stabilizer to use from now on.

        Inside Z during the exit hysteresis the recovery still runs: nothing changes. Else a
        pending stabilizer takes over, or, when anything was ``learned``, the learned targets
        waiting in the index's linear tail fold into its KD-tree (amortised: it rebuilds only
        when the tail has grown).
        """
        if current.recovering:
            return current
        if self.pending is not None:
            current, self.pending = self.pending, None
            return current
        if learned:
            current.maintain()
        return current

    @staticmethod
    def fold_targets(current: Stabilizer) -> None:
        """Fold learned targets into the index now unless a recovery runs."""
        if not current.recovering:
            current.maintain()


class SafeRepeat:
    """The safe-state shortcut: the command a state that stays safe gets without the whole rule.

    With the ``state`` trigger the common control step is a safe state after the same
    nominal as the last step's. For it the whole rule would find the input fresh (this state
    new, the nominal within its timeout), the stabilizer SAFE outside a recovery
    (:meth:`~selfstab_ros.core.stabilizer.Stabilizer.stays_safe`) and the same command in the
    table, and would change only the latest state, the consumed pair, the learning step's start
    and, after learning, the targets' fold. The arbiter offers each plain safe step's command
    (:meth:`offer`); any other input, decision or setting drops it (``command = None``).
    It halves the safe step through the arbiter: 2.3 against 1.1 us on the grid model, 2.6
    against 1.3 us on the 8-D one, both timed in one run by ``selfstab bench core
    --overhead-only``; ``test_arbiter_shortcut`` holds it to the whole rule (``shortcut=False``).

    Attributes:
        command: the command to repeat (None: the whole rule runs).
        stabilizer: the stabilizer it was decided with.
        config: the arbiter config it was decided with.

    """

    __slots__ = ('command', 'stabilizer', 'config')

    def __init__(self) -> None:
        """Start with nothing to repeat."""
        self.command: Any = None
        self.stabilizer: Any = None
        self.config: Any = None

    def offer(self, command: Any, stabilizer: Stabilizer, config: Any) -> None:
        """A plain safe step published ``command``: states that stay safe may get it again."""
        self.command, self.stabilizer, self.config = command, stabilizer, config

    def same_nominal(self, action: int | None, payload: Any) -> bool:
        """Whether passing this nominal through publishes what the command does.

        The same action and the same payload object, or equal CDR bytes or action indices (a
        raw nominal is a new bytes object each time, usually equal to the last); other
        payloads only when identical.
        """
        mine = self.command.payload
        return bool(action == self.command.action and (
            payload is mine or (type(payload) is type(mine) and type(mine) in (bytes, int)
                                and payload == mine)))

    def take(self, now_ns: int, state: Any, stabilizer: Stabilizer | None, config: Any,
             inputs: LatestInputs, pairing: Pairing, learning: LearningStep) -> bool:
        """Take ``state`` as the whole rule would and return True, or False to run the rule.

        It takes it when the stabilizer and the config are still the offered ones, the nominal
        is within ``config.nominal_timeout_ns`` and the state stays safe.
        """
        nominal_ns = inputs.nominal_ns
        if (stabilizer is None or stabilizer is not self.stabilizer
                or config is not self.config or nominal_ns is None
                or now_ns - nominal_ns > config.nominal_timeout_ns
                or not stabilizer.stays_safe(state)):
            return False
        inputs.state = state
        inputs.state_ns = now_ns
        pairing.state_new = pairing.nominal_new = False
        learning.prev_state = state
        if learning.learned:
            stabilizer.maintain()  # what a safe step between recoveries does after learning
        return True
