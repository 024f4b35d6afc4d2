"""The arbiter's safe-state shortcut gives exactly the whole rule's commands (docs/arbiter.md).

Two arbiters over identical models, one with the shortcut and one without (``shortcut=False``,
every state through the whole rule), get the same interleavings of inputs, ticks, settings and
lifecycle changes; every command and every counter must agree. A direct test shows the shortcut
does fire (the stabilizer's step is skipped) and stops firing whenever something changed.
"""
from __future__ import annotations

import copy

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from selfstab_ros.core import (
    MANHATTAN,
    Box,
    GridStateChanges,
    SafetyModel,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Command, Kind
from selfstab_ros.testing.synthetic import build_grid_model

MS = 1_000_000
S = 1_000_000_000
GRID = build_grid_model()  # Z is rows and columns 6..15, L 1..20


def state(*cells: float) -> np.ndarray:
    return np.array(cells, dtype=np.float64)


def same(a: object, b: object) -> bool:
    """Equal values; arrays element for element (NaN equal to NaN)."""
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == 'f')
    return a == b


class Counted(Stabilizer):
    """A stabilizer that counts its full steps."""

    steps = 0

    def step(self, state, nominal=None):  # type: ignore[no-untyped-def]
        self.steps += 1
        return super().step(state, nominal)


def twin(trigger: str = 'state', *, shortcut: bool = True, **stab: int) -> Arbiter:
    a = Arbiter(ArbiterConfig(trigger=trigger),
                Counted(copy.deepcopy(GRID), StabilizerConfig(**stab)), shortcut=shortcut)
    a.set_active(True, 'active')
    return a


def test_the_shortcut_skips_the_step_of_a_state_that_stays_safe_and_only_then():
    fast, whole = twin(), twin(shortcut=False)
    for a in (fast, whole):
        a.on_nominal(0, 2, payload=b'\x00\x01')
        first = a.on_state(1 * MS, state(8, 8))
        for k in range(2, 12):  # ten more safe states, each with an equal (new) nominal
            a.on_nominal(k * MS, 2, payload=bytes([0, 1]))
            assert a.on_state(k * MS, state(8, 8 + k % 3)) == first
    assert whole.stabilizer.steps == 11 and fast.stabilizer.steps == 1
    # each of these makes the next state go through the whole rule again, then repeat
    changes = [
        lambda a, t: a.on_nominal(t, 3, payload=b'\x00\x03'),     # another command
        lambda a, t: a.on_nominal(t, 2, payload=b'\x00\x01', stamp_ns=t, clock_ns=t),
        lambda a, t: a.tick(t + 600 * MS),                         # the watchdog's stop
        lambda a, t: a.set_enabled(True),
        lambda a, t: a.set_learning(False),
        lambda a, t: a.set_config(ArbiterConfig(trigger='state')),
        lambda a, t: a.on_state(t, None, error='NaN in the state'),
    ]
    now = 100 * MS
    for change in changes:
        for a in (fast, whole):
            a.stabilizer.steps = 0
        for a in (fast, whole):
            change(a, now)
            a.on_nominal(now + 700 * MS, 2, payload=b'\x00\x01')
            assert a.on_state(now + 700 * MS, state(9, 9)).kind is Kind.NOMINAL
            assert a.on_state(now + 701 * MS, state(9, 10)).kind is Kind.NOMINAL
        assert (fast.stabilizer.steps, whole.stabilizer.steps) == (1, 2), change
        now += 1 * S
    # a state outside Z, a stamped state, another trigger: never shortcut
    for a in (fast, whole):
        a.stabilizer.steps = 0
        assert a.on_state(now, state(3, 8)).kind is Kind.ACTION
        a.on_nominal(now + MS, 2, payload=b'\x00\x01')
        for k in range(2, 5):
            a.on_state(now + k * MS, state(10, 10), stamp_ns=now + k * MS)
    assert fast.stabilizer.steps == whole.stabilizer.steps == 4
    assert fast.nudges == whole.nudges == 1


def test_learning_runs_the_whole_rule_on_every_state():
    fast, whole = twin(), twin(shortcut=False)
    for a in (fast, whole):
        a.set_learning(True)
        for k in range(6):
            a.on_nominal(k * 20 * MS, 2, payload=b'\x00\x02')
            a.on_state(k * 20 * MS, state(8, 8 + k % 2))
        a.set_learning(False)  # and after it, the shortcut again
        for k in range(6, 12):
            a.on_nominal(k * 20 * MS, 2, payload=b'\x00\x02')
            a.on_state(k * 20 * MS, state(8, 8 + k % 2))
    assert fast.learned == whole.learned == 5
    assert (fast.stabilizer.steps, whole.stabilizer.steps) == (7, 12)


def test_lock_step_experiments_take_the_shortcut_too():
    fast, whole = twin(), twin(shortcut=False)
    rng = np.random.default_rng(7)
    cells = [state(*rng.integers(2, 19, 2)) for _ in range(400)]
    for a in (fast, whole):
        a.outputs = [a.step(c, nominal=2 if k % 50 else 1) for k, c in enumerate(cells)]
    assert fast.outputs == whole.outputs
    assert fast.stabilizer.steps < whole.stabilizer.steps == len(cells)


class ShortcutTwins(RuleBasedStateMachine):
    """Any interleaving: the arbiter with the shortcut answers as the one without it."""

    @initialize(trigger=st.sampled_from(['state', 'state', 'paired', 'timer']),
                between=st.sampled_from(['hold', 'nominal']), period=st.integers(1, 3),
                strategy=st.sampled_from(['greedy', 'field']))
    def setup(self, trigger, between, period, strategy):
        def make(shortcut):
            return Arbiter(ArbiterConfig(trigger=trigger, between_nudges=between),
                           Stabilizer(copy.deepcopy(GRID), StabilizerConfig(
                               nudge_period=period, strategy=strategy)), shortcut=shortcut)
        self.twins = (make(True), make(False))
        self.now = 0
        self.payload: object = b'\x00\x02'
        self.both(lambda a: a.set_active(True, 'active'))

    def both(self, call):
        fast, whole = (call(a) for a in self.twins)
        assert fast == whole, (fast, whole)
        return fast

    @rule(dt=st.sampled_from([0, MS, 20 * MS, 499 * MS, 501 * MS]))
    def wait(self, dt):
        self.now += dt

    @rule(row=st.integers(4, 17) | st.integers(0, 21), col=st.integers(4, 17))
    def good_state(self, row, col):
        self.both(lambda a: a.on_state(self.now, state(row, col)))

    @rule(row=st.integers(5, 16), col=st.integers(5, 16), steps=st.lists(st.tuples(
        st.sampled_from([20 * MS, 20 * MS, 0, 120 * MS, 501 * MS]),
        st.sampled_from(['equal', 'equal', 'equal', 'none', 'other bytes', 'other action',
                         'stamped'])), min_size=1, max_size=8))
    def safe_run(self, row, col, steps):
        """Periods of a nominal and a state near Z (where the shortcut fires), with the
        changes that must stop it: a late or missing nominal, another one, a stamp."""
        for k, (dt, nominal) in enumerate(steps):
            self.now += dt
            p = self.payload if isinstance(self.payload, bytes) else b'\x00\x02'
            cell = state(row, col + k % 2)
            if nominal == 'equal':  # a new bytes object each time, as the raw path gives
                self.both(lambda a, p=p: a.on_nominal(self.now, 2, payload=bytes(p)))
            elif nominal == 'other bytes':
                self.payload = bytes([9, k])
                self.both(lambda a: a.on_nominal(self.now, 2, payload=self.payload))
            elif nominal == 'other action':
                self.both(lambda a, p=p: a.on_nominal(self.now, 1, payload=p))
            elif nominal == 'stamped':
                self.both(lambda a, p=p: a.on_nominal(self.now, 2, payload=p,
                                                      stamp_ns=self.now, clock_ns=self.now))
            self.both(lambda a, cell=cell: a.on_state(self.now, cell))

    @rule(value=st.sampled_from([
        np.array([8.0, np.nan]), np.array([8.0, np.inf]), np.array([8.0, 8.0, 8.0]),
        np.array([8, 8]), [8.0, 8.0], np.array([1e308, 1e308]), None]))
    def odd_state(self, value):
        self.both(lambda a: a.on_state(self.now, value))

    @rule(stamped=st.booleans())
    def stamped_state(self, stamped):
        self.both(lambda a: a.on_state(self.now, state(9, 9), stamp_ns=self.now + 10 * S,
                                       clock_ns=self.now + 10 * S if stamped else None))

    @rule()
    def bad_state(self):
        self.both(lambda a: a.on_state(self.now, None, error='odometry in the wrong frame'))

    @rule(action=st.sampled_from([0, 1, 2, 3, None]),
          payload=st.sampled_from(['same', 'equal bytes', 'other bytes', 'int', 'object']))
    def nominal(self, action, payload):
        if payload == 'equal bytes' and isinstance(self.payload, bytes):
            value: object = bytes(self.payload)
        elif payload == 'other bytes':
            value = bytes([7, action or 0])
        elif payload == 'int':
            value = action
        elif payload == 'object':
            value = object()
        else:
            value = self.payload
        self.payload = value
        self.both(lambda a: a.on_nominal(self.now, action, payload=value))

    @rule(stamped=st.booleans())
    def stamped_nominal(self, stamped):
        self.both(lambda a: a.on_nominal(self.now, 2, payload=self.payload, stamp_ns=self.now,
                                         clock_ns=self.now if stamped else None))

    @rule()
    def bad_nominal(self):
        self.both(lambda a: a.on_nominal(self.now, None, error='twist beyond max_linear'))

    @rule()
    def tick(self):
        self.both(lambda a: a.tick(self.now))

    @rule(row=st.integers(0, 21), col=st.integers(4, 17), nominal=st.integers(0, 3))
    def lock_step(self, row, col, nominal):
        # Arbiter.step is the lock-step protocol (a nominal, then its state): with the state
        # trigger any input may come before; paired, a lone earlier state would be this pair's
        if self.twins[0].config.trigger == 'state':
            self.both(lambda a: a.step(state(row, col), nominal=nominal))

    @rule(active=st.booleans())
    def lifecycle(self, active):
        self.both(lambda a: a.set_active(active, 'active' if active else 'inactive'))

    @rule(enabled=st.booleans())
    def enable(self, enabled):
        self.both(lambda a: a.set_enabled(enabled))

    @rule(learning=st.booleans())
    def learn(self, learning):
        self.both(lambda a: a.set_learning(learning))

    @rule(trigger=st.sampled_from(['state', 'paired', 'timer']),
          timeout=st.sampled_from([100 * MS, 500 * MS]))
    def reconfigure(self, trigger, timeout):
        self.both(lambda a: a.set_config(ArbiterConfig(
            trigger=trigger, between_nudges=a.config.between_nudges,
            state_timeout_ns=timeout, nominal_timeout_ns=timeout)))

    @rule(period=st.integers(1, 3))
    def new_stabilizer(self, period):
        self.both(lambda a: a.set_stabilizer(Stabilizer(
            a.stabilizer.model, StabilizerConfig(nudge_period=period))))

    @rule()
    def reset(self):
        self.both(lambda a: a.reset())

    @rule()
    def flush(self):
        self.both(lambda a: a.flush_refresh())

    @precondition(lambda self: hasattr(self, 'twins'))
    @invariant()
    def same_insides(self):
        fast, whole = self.twins
        for name in ('rejected', 'last_rejection', 'nudges', 'recoveries', 'learned',
                     'not_learned', 'last_recovery_time', 'last', 'decision', 'recovering',
                     'learning', 'status', 'clock_jumps', 'nominal_ns'):
            assert getattr(fast, name) == getattr(whole, name), name
        for name in ('recovering', 'recoveries_started', 'recoveries_ended',
                     'recoveries_aborted', 'total_nudges', 'retargets'):
            assert getattr(fast.stabilizer, name) == getattr(whole.stabilizer, name), name
        # and what the next inputs meet: the latest inputs, the pairing, the learning step
        for part in ('_in', '_pairing', '_learning'):
            for slot in type(getattr(fast, part)).__slots__:
                mine, theirs = (getattr(getattr(a, part), slot) for a in self.twins)
                assert same(mine, theirs), (part, slot, mine, theirs)
        for name in ('_last_step', '_stop_kind', '_carry'):
            assert getattr(fast, name) == getattr(whole, name), name


TestShortcutTwins = ShortcutTwins.TestCase
TestShortcutTwins.settings = settings(max_examples=150, stateful_step_count=40, deadline=None)


def test_the_commands_compare_every_field():
    """The twins compare commands with ``==``: a command differing in any field is unequal."""
    base = Command(Kind.NOMINAL, 2, 'safe: Z holds', payload=b'\x00\x02', step=True)
    for other in (Command(Kind.NOMINAL, 2, 'safe: Z holds', payload=b'\x00\x03', step=True),
                  Command(Kind.NOMINAL, 2, 'safe: Z holds', payload=b'\x00\x02'),
                  Command(Kind.HOLD, 2, 'safe: Z holds', payload=b'\x00\x02', step=True)):
        assert base != other


@settings(max_examples=200, deadline=None)
@given(low=st.tuples(st.integers(0, 8), st.integers(0, 8)),
       size=st.tuples(st.integers(0, 8), st.integers(0, 8)),
       value=st.tuples(st.integers(-1, 18), st.integers(-1, 18)) | st.sampled_from(
           ['nan', 'inf', 'three', 'ints', 'list', 'huge']))
def test_stays_safe_is_true_exactly_when_the_step_is_the_plain_safe_decision(low, size, value):
    """Any Z, inside L or not (the test of Z alone serves only when Z lies inside L)."""
    safe = Box(tuple(float(x) for x in low), tuple(float(x + y) for x, y in zip(low, size)))
    model = SafetyModel.empty(('stay', 'up', 'down', 'left', 'right'),
                              Box((2.0, 2.0), (12.0, 12.0)), safe, MANHATTAN,
                              GridStateChanges.unit_moves(2))
    stab = Stabilizer(model)
    odd = {'nan': np.array([5.0, np.nan]), 'inf': np.array([np.inf, 5.0]),
           'three': np.array([5.0, 5.0, 5.0]), 'ints': np.array([5, 5]), 'list': [5.0, 5.0],
           'huge': np.array([1e308, 1e308])}
    s = odd[value] if isinstance(value, str) else state(*value)
    said = stab.stays_safe(s)
    try:
        decision = stab.step(s)
    except Exception:  # noqa: BLE001 -- a malformed state: the step raises, the test says False
        assert not said
        return
    plain = decision.mode.name == 'SAFE' and not decision.recovering and not decision.events
    assert said == (plain and isinstance(s, np.ndarray) and s.dtype == np.float64)
