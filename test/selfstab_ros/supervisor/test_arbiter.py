"""The pure arbiter: the one decision rule, driven by explicit timestamps (no ROS)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from selfstab_ros.core import Stabilizer, StabilizerConfig
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Command, Kind
from selfstab_ros.testing.synthetic import build_grid_model

MS = 1_000_000
S = 1_000_000_000
CLOCK0 = 1_700_000_000 * S
GRID = build_grid_model()


def arbiter(trigger: str = 'timer', *, between: str = 'hold', nudge_period: int = 1,
            stop_action: int | None = None, hold_action: int | None = None,
            model=GRID) -> Arbiter:
    a = Arbiter(ArbiterConfig(trigger=trigger, between_nudges=between,
                              stop_action=stop_action, hold_action=hold_action),
                Stabilizer(model, StabilizerConfig(nudge_period=nudge_period)))
    a.set_active(True, 'active')
    return a


def state(*cells: float) -> np.ndarray:
    return np.array(cells, dtype=np.float64)


def test_timer_trigger_nominal_when_safe_nudge_when_unsafe_stop_when_illegitimate():
    a = arbiter()
    assert a.tick(0).kind is Kind.STOP  # no input yet
    a.on_nominal(1 * MS, 2, payload=2)
    a.on_state(2 * MS, state(8, 8))
    cmd = a.tick(3 * MS)
    assert (cmd.kind, cmd.payload, cmd.step) == (Kind.NOMINAL, 2, True)
    again = a.tick(4 * MS)  # no fresh state: the step's command repeats, no step
    assert (again.kind, again.step) == (Kind.NOMINAL, False)
    a.on_state(5 * MS, state(3, 8))  # pushed out of Z: nudge S (row up)
    cmd = a.tick(6 * MS)
    assert (cmd.kind, cmd.action) == (Kind.ACTION, 1)
    assert [e.kind for e in cmd.events] == ['started']
    a.on_state(7 * MS, state(0, 8))  # outside L
    cmd = a.tick(8 * MS)
    assert cmd.kind is Kind.STOP and cmd.stop_kind == 'illegitimate'
    assert [e.kind for e in cmd.events] == ['aborted', 'stop']


def test_one_staleness_rule_for_decision_and_watchdog():
    for trigger in ('timer', 'state', 'paired'):
        a = arbiter(trigger)
        a.on_nominal(0, 0, payload=0)
        first = a.on_state(0, state(8, 8))
        assert trigger == 'timer' or first.kind is Kind.NOMINAL
        assert a.tick(400 * MS) is None or a.last.kind is Kind.NOMINAL
        late = a.tick(501 * MS)
        assert late.kind is Kind.STOP and late.stop_kind == 'stale state', trigger
        assert 'stale state' in late.reason
        assert [e.kind for e in late.events] == ['stop']
        assert a.tick(600 * MS).events == ()  # one stop event per reason
        assert a.decision is None  # diagnostics do not report a stale decision


def test_rejected_state_does_not_advance_the_stamp_and_future_stamps_are_rejected():
    a = arbiter('state')
    a.on_nominal(0, 0, payload=0)
    ok = a.on_state(0, state(8, 8), stamp_ns=CLOCK0, clock_ns=CLOCK0)
    assert ok.kind is Kind.NOMINAL
    # a NaN state stamped 100 s ahead: rejected, and the stamp is not taken
    bad = a.on_state(1 * MS, None, error='NaN', stamp_ns=CLOCK0 + 100 * S, clock_ns=CLOCK0)
    assert bad.kind is Kind.STOP and bad.stop_kind == 'bad state'
    # a valid state stamped far in the future (sec = 2**31 - 1): rejected
    far = a.on_state(2 * MS, state(8, 8), stamp_ns=(2 ** 31 - 1) * S, clock_ns=CLOCK0)
    assert far.kind is Kind.STOP and 'ahead of the node clock' in far.reason
    # the next real-time state is accepted
    a.on_nominal(3 * MS, 0, payload=0)
    good = a.on_state(3 * MS, state(8, 8), stamp_ns=CLOCK0 + 3 * MS, clock_ns=CLOCK0 + 3 * MS)
    assert good.kind is Kind.NOMINAL
    assert a.rejected == 2


def test_small_steps_back_are_out_of_order_and_a_big_jump_back_re_anchors():
    a = arbiter('state')
    a.on_nominal(0, 0, payload=0)
    a.on_state(0, state(8, 8), stamp_ns=CLOCK0, clock_ns=CLOCK0)
    old = a.on_state(MS, state(8, 8), stamp_ns=CLOCK0 - 100 * MS, clock_ns=CLOCK0)
    assert old.kind is Kind.STOP and 'out of order' in old.reason
    a.on_nominal(2 * MS, 0, payload=0)
    loop = a.on_state(2 * MS, state(8, 8), stamp_ns=CLOCK0 - 60 * S, clock_ns=CLOCK0)
    assert loop.kind is Kind.NOMINAL and [e.kind for e in loop.events] == ['clock_jump']
    # the node clock itself jumping back (sim restart) re-anchors too
    a.on_nominal(3 * MS, 0, payload=0)
    restart = a.on_state(3 * MS, state(8, 8), stamp_ns=5 * S, clock_ns=5 * S)
    assert restart.kind is Kind.NOMINAL
    assert 'clock_jump' in [e.kind for e in restart.events]
    assert a.clock_jumps == 2


def test_paired_trigger_waits_for_the_pair_then_the_watchdog_stops():
    a = arbiter('paired')
    assert a.on_state(0, state(8, 8)) is None
    assert a.tick(100 * MS) is None  # waiting for its nominal, within nominal_timeout
    cmd = a.on_nominal(150 * MS, 3, payload=3)
    assert (cmd.kind, cmd.payload) == (Kind.NOMINAL, 3)
    assert a.on_nominal(200 * MS, 1, payload=1) is None
    stale = a.tick(800 * MS)
    assert stale.kind is Kind.STOP


def test_paired_trigger_after_a_rejected_state_each_command_answers_its_own_pair():
    # state k then its nominal k (the lock-step protocol); state 3 is rejected (say, an
    # odometry in the wrong frame) and the policy still answers it with nominal 3
    a = arbiter('paired')
    answers = {}
    for k in range(1, 8):
        now = k * MS
        if k == 3:
            bad = a.on_state(now, None, error='odometry in the wrong frame')
            assert bad.kind is Kind.STOP and bad.stop_kind == 'bad state'
            assert a.on_nominal(now, k, payload=k) is None  # the rejected state's answer
            continue
        assert a.on_state(now, state(8, 8)) is None
        cmd = a.on_nominal(now, k, payload=k)
        assert cmd.kind is Kind.NOMINAL and cmd.step
        answers[k] = cmd.payload
    assert answers == {k: k for k in (1, 2, 4, 5, 6, 7)}


def test_paired_trigger_a_late_answer_to_a_rejected_state_is_not_paired_with_the_next():
    a = arbiter('paired')
    a.on_state(0, state(8, 8))
    assert a.on_nominal(0, 1, payload=1).payload == 1
    assert a.on_state(MS, None, error='NaN').kind is Kind.STOP  # state 2 rejected
    assert a.on_state(2 * MS, state(8, 8)) is None  # state 3 before the answer to state 2
    assert a.on_nominal(2 * MS, 2, payload=2) is None  # the answer to state 2: not paired
    cmd = a.on_nominal(3 * MS, 3, payload=3)
    assert (cmd.kind, cmd.payload, cmd.step) == (Kind.NOMINAL, 3, True)
    # a rejected nominal ends its pair with the stop: the next pair is again its own
    a.on_state(4 * MS, state(8, 8))
    assert a.on_nominal(4 * MS, None, error='twist beyond max_linear').kind is Kind.STOP
    a.on_state(5 * MS, state(8, 8))
    assert a.on_nominal(5 * MS, 5, payload=5).payload == 5


def test_paired_trigger_nominal_first_a_lone_rejected_state_owns_no_nominal():
    # nominal k then state k (both queued: the executor takes the nominal first); a state
    # nobody answers (no nominal came before it) is rejected and owns nothing
    a = arbiter('paired')
    a.on_nominal(0, 1, payload=1)
    assert a.on_state(0, state(8, 8)).payload == 1
    assert a.on_state(MS, None, error='NaN').kind is Kind.STOP
    a.on_nominal(2 * MS, 2, payload=2)
    cmd = a.on_state(2 * MS, state(8, 8))
    assert (cmd.kind, cmd.payload, cmd.step) == (Kind.NOMINAL, 2, True)


def test_hold_between_nudges_is_the_hold_command_or_the_nominal_as_configured():
    for between, kind in (('hold', Kind.HOLD), ('nominal', Kind.NOMINAL)):
        a = arbiter('state', between=between, nudge_period=2, hold_action=None)
        a.on_nominal(0, 2, payload=2)
        first = a.on_state(0, state(3, 8))
        assert first.kind is Kind.ACTION  # a recovery starts with a nudge (step 0)
        a.on_nominal(MS, 2, payload=2)
        second = a.on_state(MS, state(4, 8))
        assert second.kind is kind and 'between nudges' in second.reason


def test_disabled_passes_the_nominal_through_even_outside_l():
    a = arbiter('state')
    a.set_enabled(False)
    a.on_nominal(0, 1, payload=1)
    assert a.on_state(0, state(0, 0)).kind is Kind.NOMINAL
    a.set_active(False, 'inactive: deactivated')
    cmd = a.on_state(MS, state(8, 8))
    assert cmd.kind is Kind.STOP and cmd.reason == 'inactive: deactivated'


def test_learning_records_only_control_steps_whose_command_was_an_action():
    model = build_grid_model()
    before = int(model.omega.transitions.sum())
    a = arbiter('paired', stop_action=None, model=model)
    a.set_learning(True)
    a.on_nominal(0, 2, payload=2)
    a.on_state(0, state(8, 8))          # step 1: nominal E (an action)
    a.on_nominal(MS, None, payload=np.zeros(6))
    a.on_state(MS, state(8, 9))         # learns (8,8) E (8,9); step 2: an idle twist
    a.on_nominal(2 * MS, 2, payload=2)
    a.on_state(2 * MS, state(8, 9))     # not learned: the idle twist is no action
    a.on_nominal(3 * MS, 2, payload=2)
    a.on_state(3 * MS, state(8, 10))    # learns (8,9) E (8,10)
    assert a.learned == 2
    assert int(model.omega.transitions.sum()) == before + 2
    # an input problem forgets the step: the transition across it is not learned
    a.tick(900 * MS)
    a.on_nominal(901 * MS, 2, payload=2)
    a.on_state(901 * MS, state(8, 11))
    assert a.learned == 2


def test_a_stop_command_that_is_an_action_is_learned_as_that_action():
    model = build_grid_model()
    a = arbiter('paired', stop_action=None, model=model)
    a.set_learning(True)
    a.on_nominal(0, 0, payload=0)
    a.on_state(0, state(0, 8))  # illegitimate: stop (no action's command)
    a.on_nominal(MS, 0, payload=0)
    a.on_state(MS, state(8, 8))
    assert a.learned == 0


def test_a_changed_stabilizer_waits_for_the_running_recovery():
    a = arbiter('state')
    a.on_nominal(0, 0, payload=0)
    a.on_state(0, state(3, 8))
    new = Stabilizer(GRID, StabilizerConfig(nudge_period=3))
    old = a.stabilizer
    a.set_stabilizer(new)
    assert a.stabilizer is old
    a.on_nominal(MS, 0, payload=0)
    a.on_state(MS, state(4, 8))
    for k, row in enumerate((5, 6)):
        a.on_nominal((2 + k) * MS, 0, payload=0)
        a.on_state((2 + k) * MS, state(row, 8))
    assert a.stabilizer is new


def test_config_is_checked():
    with pytest.raises(ConfigError, match='trigger'):
        ArbiterConfig(trigger='sometimes')
    with pytest.raises(ConfigError, match='state_timeout_ns'):
        ArbiterConfig(state_timeout_ns=0)


class ArbiterMachine(RuleBasedStateMachine):
    """Any interleaving of inputs, ticks, clock jumps and model events (the arbiter's guarantees).

    Invariants checked on every command: it is a configured command; stop whenever input is
    stale, bad, missing or the node inactive; nominal exactly when the input is fresh and the
    consumed state is safe (or supervision is disabled); events consistent with the output.
    """

    TIMEOUT = 500 * MS

    @initialize(trigger=st.sampled_from(['timer', 'state', 'paired']),
                between=st.sampled_from(['hold', 'nominal']),
                period=st.integers(1, 3), stop=st.sampled_from([None, 0]))
    def setup(self, trigger, between, period, stop):
        self.arbiter = Arbiter(ArbiterConfig(trigger=trigger, between_nudges=between,
                                             stop_action=stop, hold_action=stop),
                               Stabilizer(GRID, StabilizerConfig(nudge_period=period)))
        self.between = between
        self.stop = stop
        self.now = 0
        self.clock = CLOCK0
        self.state_at = None   # when the latest good state arrived (shadow of the rule)
        self.nominal_at = None
        self.bad_state = self.bad_nominal = False
        self.last_state = None
        self.arbiter.set_active(True, 'active')
        self.active = True
        self.enabled = True
        self.rejections = 0
        self.lockstep = True  # every input so far came as a pair (state k, then nominal k)
        self.pairs = 0
        self.last_stamp = self.last_clock = None  # shadow of the state stamp guard
        self.step_enabled = True  # enabled at the last control step (its command repeats)

    # --- inputs ---------------------------------------------------------------------

    @rule(dt=st.sampled_from([0, MS, 100 * MS, 300 * MS, 499 * MS, 501 * MS, 2 * S])
          | st.integers(0, 800 * MS))
    def wait(self, dt):
        self.now += dt
        self.clock += dt

    def state_in(self, row, col):
        """Send a good state stamped now; return whether the stamp guard accepted it."""
        cmd = self.arbiter.on_state(self.now, state(row, col), stamp_ns=self.clock,
                                    clock_ns=self.clock)
        if self.last_clock is not None and self.last_clock - self.clock >= S:
            self.last_stamp = None  # the node clock went back: re-anchored
        self.last_clock = self.clock
        if (self.last_stamp is not None and self.clock < self.last_stamp
                and self.last_stamp - self.clock < S):
            self.bad_state = True  # a small step back: out of order
            self.rejections += 1
            self.check(cmd, rejected=True)
            return False
        self.last_stamp = self.clock
        self.state_at, self.bad_state, self.last_state = self.now, False, (row, col)
        self.check(cmd)
        return True

    @rule(row=st.integers(-1, 22), col=st.integers(-1, 22))
    def good_state(self, row, col):
        self.lockstep = False
        self.state_in(row, col)

    @rule(ahead=st.booleans())
    def bad_state_in(self, ahead):
        if ahead:  # valid values, stamp far ahead of the clock
            cmd = self.arbiter.on_state(self.now, state(8, 8), stamp_ns=self.clock + 5 * S,
                                        clock_ns=self.clock)
            if self.last_clock is not None and self.last_clock - self.clock >= S:
                self.last_stamp = None
            self.last_clock = self.clock
        else:
            cmd = self.arbiter.on_state(self.now, None, error='NaN in the state')
        self.bad_state = True
        self.rejections += 1
        self.lockstep = False
        self.check(cmd, rejected=True)

    @rule(action=st.sampled_from([0, 1, 2, 3, None]))
    def good_nominal(self, action):
        cmd = self.arbiter.on_nominal(self.now, action, payload=action)
        self.nominal_at, self.bad_nominal = self.now, False
        self.lockstep = False
        self.check(cmd)

    @rule()
    def bad_nominal_in(self):
        cmd = self.arbiter.on_nominal(self.now, None, error='twist beyond max_linear')
        self.bad_nominal = True
        self.rejections += 1
        self.lockstep = False
        self.check(cmd, rejected=True)

    @rule(row=st.integers(-1, 22), col=st.integers(-1, 22), state_ok=st.booleans(),
          nominal_ok=st.booleans(), answered=st.booleans())
    def pair(self, row, col, state_ok, nominal_ok, answered):
        """The lock-step protocol: state k, then the policy's nominal k (payload k).

        Paired, while every input came this way, the command that completes a good pair is
        that pair's control step (its own nominal), whatever was rejected before.
        """
        self.pairs += 1
        k = ('pair', self.pairs)
        if state_ok:
            state_ok = self.state_in(row, col)
        else:
            cmd = self.arbiter.on_state(self.now, None, error='odometry in the wrong frame')
            self.bad_state = True
            self.rejections += 1
            self.check(cmd, rejected=True)
        if not answered:  # the policy did not answer: lock-step pairing is lost
            self.lockstep = False
            return
        if nominal_ok:
            cmd = self.arbiter.on_nominal(self.now, 2, payload=k)
            self.nominal_at, self.bad_nominal = self.now, False
            self.check(cmd)
        else:
            cmd = self.arbiter.on_nominal(self.now, None, error='twist beyond max_linear')
            self.bad_nominal = True
            self.rejections += 1
            self.check(cmd, rejected=True)
        if (self.lockstep and self.arbiter.config.trigger == 'paired' and state_ok
                and nominal_ok and self.active):
            assert cmd is not None and cmd.step, (k, cmd)
            if cmd.kind is Kind.NOMINAL:
                assert cmd.payload == k, (k, cmd)

    @rule()
    def tick(self):
        cmd = self.arbiter.tick(self.now)
        if self.arbiter.config.trigger == 'timer':
            assert cmd is not None
        self.check(cmd)

    @rule(back=st.integers(2, 100))
    def clock_jumps_back(self, back):
        self.clock -= back * S

    # --- model and lifecycle events -------------------------------------------------

    @rule(active=st.booleans())
    def lifecycle(self, active):
        self.arbiter.set_active(active, 'active' if active else 'inactive: deactivated')
        if active and not self.active:
            self.state_at = self.nominal_at = None
            self.bad_state = self.bad_nominal = False
            self.lockstep = True  # activation forgets every input
            self.last_stamp = None
        self.active = active

    @rule(enabled=st.booleans())
    def enable(self, enabled):
        self.arbiter.set_enabled(enabled)
        self.enabled = enabled

    @rule(learning=st.booleans())
    def learn(self, learning):
        self.arbiter.set_learning(learning)

    @rule(period=st.integers(1, 3))
    def new_stabilizer(self, period):
        self.arbiter.set_stabilizer(Stabilizer(GRID, StabilizerConfig(nudge_period=period)))

    # --- the guarantees -------------------------------------------------------------

    def input_bad(self):
        return (not self.active or self.bad_state or self.bad_nominal or self.state_at is None
                or self.now - self.state_at > self.TIMEOUT or self.nominal_at is None
                or self.now - self.nominal_at > self.TIMEOUT)

    def check(self, cmd: Command | None, rejected: bool = False):
        if cmd is None:
            return
        assert isinstance(cmd.kind, Kind)
        kinds = [e.kind for e in cmd.events]
        if cmd.kind is Kind.ACTION:
            assert cmd.action in (0, 1, 2, 3)
        if cmd.kind in (Kind.STOP, Kind.HOLD):
            assert cmd.action == self.stop
        if cmd.kind is Kind.STOP:
            assert cmd.reason
        else:
            assert 'stop' not in kinds
        if rejected:
            assert 'rejected' in kinds and cmd.kind is Kind.STOP
        if self.input_bad():
            assert cmd.kind is Kind.STOP, (cmd, self.__dict__)
        if cmd.kind is Kind.NOMINAL:
            assert not self.input_bad()
            row, col = self.last_state
            in_z = 6 <= row <= 15 and 6 <= col <= 15
            enabled = self.enabled if cmd.step else self.step_enabled
            assert not enabled or in_z or self.between == 'nominal'
        if cmd.step and not self.input_bad() and self.enabled:
            row, col = self.last_state
            if 6 <= row <= 15 and 6 <= col <= 15:
                assert cmd.kind is Kind.NOMINAL
            if not (1 <= row <= 20 and 1 <= col <= 20):
                assert cmd.kind is Kind.STOP and cmd.stop_kind == 'illegitimate'
        if cmd.step:
            self.step_enabled = self.enabled
        if 'ended' in kinds:
            assert cmd.kind is Kind.NOMINAL
        if 'started' in kinds:
            assert cmd.kind in (Kind.ACTION, Kind.STOP, Kind.HOLD, Kind.NOMINAL)

    @precondition(lambda self: hasattr(self, 'arbiter'))
    @invariant()
    def counters(self):
        assert self.arbiter.rejected == self.rejections
        assert self.arbiter.decision is None or self.arbiter.last.kind is not Kind.STOP \
            or self.arbiter.last.stop_kind in ('illegitimate', 'no recovery')


TestArbiterMachine = ArbiterMachine.TestCase
TestArbiterMachine.settings = settings(max_examples=300, stateful_step_count=50, deadline=None)


def test_the_arbiter_and_its_setup_load_no_rclpy():
    import subprocess
    import sys
    code = ('import sys, selfstab_ros.supervisor.arbiter, selfstab_ros.supervisor.prepare; '
            'from selfstab_ros.supervisor import prepare; '
            'prepare.from_params_file("config/supervisor_lander.yaml").new_arbiter(); '
            'sys.exit(int("rclpy" in sys.modules))')
    from pathlib import Path
    root = Path(__file__).resolve().parents[3]
    assert subprocess.run([sys.executable, '-c', code], cwd=root, timeout=60).returncode == 0
