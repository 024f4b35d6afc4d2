"""The learned model of the nominal policy and the keep/override rule that rolls it out."""
import numpy as np
import pytest

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig
from selfstab_ros.core.strategies.nominal_model import NominalModel
from selfstab_ros.core.strategies.plan import PlannerConfig, PlanStrategy
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Kind
from selfstab_ros.worlds.holonomic import ACTIONS

from .test_planner import HOLONOMIC

WEST, EAST, STOP = ACTIONS.index('west'), ACTIONS.index('east'), ACTIONS.index('stop')
#: well outside Z (|x| <= 1), moving back slowly: one block of west is not enough on its own
FAR_OUT = np.array([1.6, 0.0, -0.5, 0.0])
ETA = np.array([1.0, 0.0, 0.0, 0.0])


def _quadrant_policy(s):
    """A known policy on 2-D states: its action is the quadrant's number."""
    return int(s[0] > 0) + 2 * int(s[1] > 0)


def _points(n, seed, dim=2, low=-1.0, high=1.0):
    return np.random.default_rng(seed).uniform(low, high, (n, dim))


def test_the_policy_model_predicts_a_known_policy():
    m = NominalModel(2, 4, capacity=5000, k=5, rebuild_every=500)
    for s in _points(3000, seed=1):
        m.record(s, _quadrant_policy(s))
    test = _points(2000, seed=2)
    away = np.min(np.abs(test), axis=1) > 0.1  # away from the quadrant borders
    predicted = m.predict(test)
    truth = np.array([_quadrant_policy(s) for s in test])
    assert np.all(predicted[away] == truth[away])
    assert np.mean(predicted == truth) > 0.97  # only near the borders may k=5 vote wrongly


def test_the_policy_model_is_bounded_and_forgets_the_oldest_pairs():
    m = NominalModel(2, 2, capacity=100, k=3, rebuild_every=10)
    pts = _points(250, seed=3)
    for i, s in enumerate(pts):
        m.record(s, 0 if i < 150 else 1)  # the policy changed after 150 steps
    assert len(m) == 100
    assert np.all(m.predict(_points(50, seed=4)) == 1)  # only the recent policy is left
    m.record(pts[0], 7)  # an action outside the model's: ignored
    assert len(m) == 100


def test_the_policy_model_is_deterministic_and_breaks_ties_by_distance():
    a, b = NominalModel(2, 4, k=4), NominalModel(2, 4, k=4)
    for s in _points(400, seed=5):
        a.record(s, _quadrant_policy(s))
        b.record(s, _quadrant_policy(s))
    test = _points(300, seed=6)
    assert np.array_equal(a.predict(test), b.predict(test))
    tie = NominalModel(1, 2, k=2)
    tie.record([0.0], 0)
    tie.record([1.0], 1)
    assert tie.predict([[0.3], [0.7]], scale=[1.0]).tolist() == [0, 1]


def test_the_kd_tree_is_rebuilt_only_every_n_additions():
    m = NominalModel(2, 4, k=3, rebuild_every=100)
    with pytest.raises(InvalidInputError, match='needs k=3'):
        m.predict([[0.0, 0.0]])
    for s in _points(50, seed=7):
        m.record(s, 0)
    m.predict([[0.0, 0.0]])
    for s in _points(99, seed=8):
        m.record(s, 1)
    m.predict([[0.0, 0.0]])
    assert m.builds == 1  # 99 additions: the old tree answers
    m.record([0.0, 0.0], 1)
    m.predict([[0.0, 0.0]])
    assert m.builds == 2
    with pytest.raises(ConfigError):
        NominalModel(2, 4, k=0)
    with pytest.raises(ConfigError):
        PlannerConfig(policy_capacity=0)


def _plan_pm(later, *, pairs=500):
    """plan with the policy rollout, its model fed a nominal that plays ``later`` everywhere."""
    _, model, store = HOLONOMIC
    plan = PlanStrategy(model, transitions=store, horizon=2, hold=3, nominal_margin=0.05,
                        nominal_rollout='policy')
    rng = np.random.default_rng(0)
    for s in np.column_stack([rng.uniform(-1, 2, pairs), rng.uniform(-1, 1, (pairs, 3))]):
        plan.record_nominal(s, later)
    return model, plan


def test_the_nominal_is_kept_only_when_the_policy_goes_on_bringing_the_robot_back():
    _, keeps = _plan_pm(WEST)
    kept = keeps.choose_with_nominal(FAR_OUT, ETA, WEST)
    assert kept.keeps_nominal and keeps.last_plan.kept_nominal
    # the same nominal action now, but a policy that turns east after it: overridden, where
    # the recorded behaviour (random actions here: no drift) would have kept it
    _, turns = _plan_pm(EAST)
    overridden = turns.choose_with_nominal(FAR_OUT, ETA, WEST)
    assert not overridden.keeps_nominal and not turns.last_plan.kept_nominal
    assert turns.last_plan.nominal_cost > turns.last_plan.cost + 0.05
    _, model, store = HOLONOMIC
    behaviour = PlanStrategy(model, transitions=store, horizon=2, hold=3, nominal_margin=0.05,
                             nominal_rollout='behaviour')
    assert behaviour.choose_with_nominal(FAR_OUT, ETA, WEST).keeps_nominal
    # a policy that stops after one block is no better
    _, stops = _plan_pm(STOP)
    assert not stops.choose_with_nominal(FAR_OUT, ETA, WEST).keeps_nominal


def test_without_enough_pairs_the_policy_rollout_is_the_behaviours():
    _, model, store = HOLONOMIC
    empty = PlanStrategy(model, transitions=store, horizon=2, hold=3, nominal_margin=0.05,
                         nominal_rollout='policy')
    behaviour = PlanStrategy(model, transitions=store, horizon=2, hold=3, nominal_margin=0.05,
                             nominal_rollout='behaviour')
    assert empty.records_nominal and not behaviour.records_nominal
    assert empty.choose_with_nominal(FAR_OUT, ETA, WEST) == behaviour.choose_with_nominal(
        FAR_OUT, ETA, WEST)
    assert empty.last_plan == behaviour.last_plan


def test_the_arbiter_feeds_every_step_to_the_policy_model_and_keeps_or_overrides():
    _, model, store = HOLONOMIC

    def arbiter():
        plan = PlanStrategy(model, transitions=store, horizon=2, hold=3, nominal_margin=0.05,
                            nominal_rollout='policy')
        arb = Arbiter(ArbiterConfig(trigger='paired'),
                      Stabilizer(model, StabilizerConfig(strategy='lookahead'), strategy=plan))
        arb.set_active(True, 'active')
        return arb, plan

    rng = np.random.default_rng(1)
    safe = np.column_stack([rng.uniform(-1, 1, (300, 2)), rng.uniform(-1, 1, (300, 2))])
    for later, keep in ((WEST, True), (EAST, False)):
        arb, plan = arbiter()
        for s in safe:  # inside Z: every command passes, and every pair is recorded
            assert arb.step(s, later, payload='policy').kind is Kind.NOMINAL
        assert len(plan.nominal_model) == 300
        command = arb.step(FAR_OUT, WEST, payload='the policy says west')
        assert len(plan.nominal_model) == 301  # the out-of-Z step is recorded too
        decision = command.decision
        if keep:
            assert command.kind is Kind.NOMINAL and decision.mode is Mode.NOMINAL
            assert command.payload == 'the policy says west' and arb.nudges == 0
        else:
            assert command.kind is Kind.ACTION and decision.mode is Mode.NUDGE
            assert command.action == plan.last_plan.actions[0] and arb.nudges == 1
    # strategies without a policy model are not fed (no call on the hot path)
    plain = Stabilizer(model, StabilizerConfig(strategy='lookahead'))
    assert plain._record_nominal is None
