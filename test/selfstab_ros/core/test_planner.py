import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core.dynamics import LearnedDynamics
from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.core.strategies import make_strategy
from selfstab_ros.core.strategies.cost import SafetyTerm
from selfstab_ros.core.strategies.plan import PlannerConfig, PlanStrategy
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.worlds.holonomic import ACTIONS, STATE_NAMES, HolonomicWorld


def linear_store(a_mat, b_vecs, n=3000, seed=0):
    rng = np.random.default_rng(seed)
    dim = a_mat.shape[0]
    store = TransitionStore(dim, len(b_vecs), capacity=n, seed=seed)
    s = rng.uniform(-2, 2, (n, dim))
    acts = rng.integers(0, len(b_vecs), n)
    s2 = s @ a_mat.T + np.asarray(b_vecs)[acts]
    store.add_many(s, acts, s2)
    return store


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_linear_fit_is_exact_on_linear_dynamics(seed):
    rng = np.random.default_rng(seed)
    a_mat = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    b_vecs = rng.normal(size=(4, 3))
    store = linear_store(a_mat, b_vecs, seed=seed)
    local = LearnedDynamics(store, k=24, ridge=0.0)
    center = rng.uniform(-1, 1, 3)
    fit = local.around(center)
    probe = center + 0.3 * rng.normal(size=(8, 3))
    acts = rng.integers(0, 4, 8)
    expect = probe @ a_mat.T + b_vecs[acts]
    np.testing.assert_allclose(fit.predict(probe, acts), expect, atol=1e-6)
    np.testing.assert_allclose(local.predict(probe, acts), expect, atol=1e-6)
    assert fit.local.all() and (fit.support == 24).all()


def test_predict_far_from_the_data_is_the_mean_change_flagged_unknown_never_clipped():
    store = linear_store(np.eye(2), [[1.0, 0.0], [0.0, 1.0]], n=400)
    local = LearnedDynamics(store, k=8, radius=0.5)
    far = np.array([[50.0, 50.0]])
    assert local.support(far, [0]).tolist() == [0]
    assert not local.known(far, [0]).any()
    fit = local.around(far[0])
    assert not fit.local.any()
    # the action's mean change from where the state is: far outside the recorded range
    np.testing.assert_allclose(local.predict(far, [0])[0], far[0] + local.mean_delta[0])
    assert local.predict(far, [0])[0][0] > local.recorded_high[0] + 40
    mean_only = LearnedDynamics(store, k=8, fit='mean')
    np.testing.assert_allclose(mean_only.predict([[0.0, 0.0]], [1])[0], [0.0, 1.0], atol=1e-9)


def test_learned_dynamics_rejects_bad_parameters_and_inputs():
    store = linear_store(np.eye(2), [[1.0, 0.0]], n=50)
    for kwargs in ({'k': 0}, {'radius': 0.0}, {'min_support': 40, 'k': 32},
                   {'ridge': -1.0}, {'fit': 'cubic'}, {'scale': [1.0]}):
        with pytest.raises(ConfigError):
            LearnedDynamics(store, **kwargs)
    local = LearnedDynamics(store)
    with pytest.raises(InvalidInputError):
        local.predict([[0.0, math.nan]], [0])
    with pytest.raises(InvalidInputError):
        local.predict([[0.0, 0.0]], [3])


def holonomic_model_and_store(episodes=60, seed=0):
    world = HolonomicWorld()
    legit = Box((-3.0, -3.0, -5.0, -5.0), (3.0, 3.0, 5.0, 5.0))
    safe = Box((-1.0, -1.0, -5.0, -5.0), (1.0, 1.0, 5.0, 5.0))
    changes = SignStateChanges.for_attributes(STATE_NAMES, dead_band=1e-4)
    model = SafetyModel.empty(ACTIONS, legit, safe, Metric(1.0, (1.0, 1.0, 0.0, 0.0)), changes,
                              state_names=STATE_NAMES)
    store = TransitionStore(4, len(ACTIONS), capacity=20_000, seed=seed)
    rng = np.random.default_rng(seed)
    for ep in range(episodes):
        world.reset(seed=seed + ep, state=np.concatenate([rng.uniform(-2.5, 2.5, 2),
                                                            rng.uniform(-1.5, 1.5, 2)]))
        for _ in range(150):
            s = world.state
            a = int(rng.integers(0, len(ACTIONS)))
            s2 = world.step_action(a)
            if not legit.contains(s2):
                break
            store.add(s, a, s2)
            model.observe(s, a, s2)
    return world, model, store


#: one small recorded world for the Hypothesis tests (function-scoped fixtures do not mix)
HOLONOMIC = holonomic_model_and_store(episodes=30, seed=1)


@pytest.fixture(scope='module')
def holonomic():
    return holonomic_model_and_store()


def test_plan_brings_the_shoved_robot_back_into_z(holonomic):
    world, model, store = holonomic
    rng = np.random.default_rng(5)
    for trial in range(12):
        plan = PlanStrategy(model, transitions=store, horizon=3, hold=3)
        stab = Stabilizer(model, StabilizerConfig(strategy='lookahead'), strategy=plan)
        start = np.concatenate([rng.uniform(1.3, 2.3, 2) * rng.choice([-1, 1], 2),
                                rng.uniform(-1.0, 1.0, 2)])
        world.reset(state=start)
        for _ in range(120):
            d = stab.step(world.state)
            assert d.mode is not Mode.STOP
            if d.mode is Mode.SAFE:
                break
            world.step_action(d.action if d.mode is Mode.NUDGE else 0)
        assert model.is_safe(world.state), f'trial {trial} from {start} not back in Z'
        assert plan.fallbacks == 0 and plan.last_plan is not None


def test_plan_without_data_is_lookahead(holonomic):
    _, model, store = holonomic
    empty = TransitionStore(4, len(ACTIONS))
    plan = PlanStrategy(model, transitions=empty)
    look = make_strategy('lookahead', model)
    s, target = np.array([2.0, 0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])
    assert plan.choose(s, target) == look.choose(s, target)
    assert plan.fallbacks == 1 and plan.last_plan is None
    assert plan.transitions is empty
    assert PlanStrategy(model).transitions is getattr(model, 'transitions', None)


def test_safety_terms_veto_the_fastest_way_in(holonomic):
    _, model, store = holonomic
    s = np.array([1.5, 0.0, 0.0, 0.0])
    free = PlanStrategy(model, transitions=store, horizon=2, hold=3)
    assert free.choose(s, np.array([1.0, 0.0, 0.0, 0.0])).action == ACTIONS.index('west')
    # forbid moving west faster than 0.1 m/s: going back in is now slower than waiting
    capped = PlanStrategy(model, transitions=store, horizon=2, hold=3,
                          safety_terms=({'attribute': 'vx', 'low': -0.1, 'weight': 100.0},))
    assert capped.choose(s, np.array([1.0, 0.0, 0.0, 0.0])).action != ACTIONS.index('west')


def test_make_strategy_builds_plan_and_checks_options(holonomic):
    _, model, store = holonomic
    plan = make_strategy('plan', model, transitions=store, horizon=2)
    assert plan.name == 'plan' and plan.config.horizon == 2
    with pytest.raises(ConfigError):
        make_strategy('plan', model, horizont=2)
    with pytest.raises(ConfigError):
        PlanStrategy(model, transitions=store, horizon=20)
    with pytest.raises(ConfigError):
        PlanStrategy(model, transitions=store,
                     safety_terms=(SafetyTerm('altitude', 0.0, 1.0),))
    with pytest.raises(ConfigError):
        PlannerConfig(safety_terms=({'low': 0.0},))
    with pytest.raises(ConfigError):
        SafetyTerm('x', 1.0, 0.0)


def brute_force_costs(plan, fit, state):
    """Each sequence simulated on its own with LocalFit.predict: the rollout's specification."""
    cfg, n = plan.config, len(plan.model.actions)
    costs = []
    for index in range(n ** cfg.horizon):
        seq = [(index // n ** (cfg.horizon - 1 - h)) % n for h in range(cfg.horizon)]
        s, path, running = state[None, :], 0.0, 0.0
        for a in seq:
            for step in range(cfg.hold):
                act = a if step == 0 or cfg.between == 'hold' else n
                s = fit.predict(s, np.array([act]))
                path += plan.cost.distance_to_safety(s)[0]
                running += plan.cost.penalties(s)[0]
        for _ in range(cfg.tail):
            s = fit.predict(s, np.array([n]))
            path += plan.cost.distance_to_safety(s)[0]
            running += plan.cost.penalties(s)[0]
        steps = cfg.horizon * cfg.hold + cfg.tail
        costs.append(plan.cost.distance_to_safety(s)[0] + cfg.path_weight * path / steps + running)
    return np.array(costs)


@settings(max_examples=15, deadline=None)
@given(st.integers(1, 3), st.integers(1, 3), st.sampled_from(['hold', 'behaviour']),
       st.integers(0, 3), st.integers(0, 1000))
def test_vectorised_rollout_equals_simulating_each_sequence(horizon, hold, between, tail, seed):
    _, model, store = HOLONOMIC
    rng = np.random.default_rng(seed)
    plan = PlanStrategy(model, transitions=store, horizon=horizon, hold=hold, between=between,
                        tail=tail, safety_terms=({'attribute': 'vy', 'low': -0.2,
                                                  'weight': 3.0},))
    state = np.concatenate([rng.uniform(-2.5, 2.5, 2), rng.uniform(-1, 1, 2)])
    fit = plan.local_model().around(state, behaviour=True)
    costs, _, _ = plan._rollout(fit, state)
    np.testing.assert_allclose(costs, brute_force_costs(plan, fit, state), rtol=1e-9,
                               atol=1e-12)
    nudge = plan.choose(state, np.zeros(4))
    assert nudge.action == plan.last_plan.actions[0]
    assert plan.last_plan.cost == pytest.approx(costs.min())


def test_behaviour_pseudo_action_is_the_mean_of_all_actions_nearby():
    store = linear_store(np.eye(2), [[1.0, 0.0], [-1.0, 0.0]], n=4000)
    local = LearnedDynamics(store, k=200, fit='mean')
    # half the nearby transitions moved +1, half -1 in x: the behaviour moved about 0
    out = local.predict([[0.0, 0.0]], [local.behaviour])[0]
    assert abs(out[0]) < 0.3 and local.support([[0.0, 0.0]], [2]).tolist() == [200]
    with pytest.raises(InvalidInputError):
        local.predict([[0.0, 0.0]], [3])



def test_local_model_is_rebuilt_only_when_the_store_changed(holonomic):
    _, model, _ = holonomic
    store = linear_store(np.eye(4), np.eye(4)[[0, 1, 2, 3, 0]], n=500)
    plan = PlanStrategy(model, transitions=store, horizon=1)
    first = plan.local_model()
    plan.refresh()
    assert plan.local_model() is first  # unchanged store: kept
    store.add(np.zeros(4), 0, np.ones(4))  # full store: a reservoir swap or a rejection
    plan.refresh()
    rebuilt = plan.local_model()
    assert (rebuilt is first) == (store.version == first.version)
    growing = TransitionStore(4, 5, capacity=1000)
    growing.merge(linear_store(np.eye(4), np.eye(4)[[0, 1, 2, 3, 0]], n=200))
    plan = PlanStrategy(model, transitions=growing, horizon=1)
    small = plan.local_model()
    growing.merge(linear_store(np.eye(4), np.eye(4)[[0, 1, 2, 3, 0]], n=400, seed=1))
    assert plan.local_model() is not small and plan.local_model().size == len(growing) == 600


def test_trimmed_fit_ignores_pushes_inside_recorded_transitions():
    rng = np.random.default_rng(4)
    a_mat = np.eye(3) + 0.05 * rng.normal(size=(3, 3))
    b_vecs = 0.1 * rng.normal(size=(2, 3))
    n = 4000
    s = rng.uniform(-2, 2, (n, 3))
    acts = rng.integers(0, 2, n)
    s2 = s @ a_mat.T + b_vecs[acts]
    pushed = rng.random(n) < 0.1
    s2[pushed, 0] += rng.choice([-1.0, 1.0], pushed.sum()) * rng.uniform(0.5, 1.0, pushed.sum())
    store = TransitionStore(3, 2, capacity=n)
    store.add_many(s, acts, s2)
    probe = rng.uniform(-1, 1, (50, 3))
    pa = rng.integers(0, 2, 50)
    expect = probe @ a_mat.T + b_vecs[pa]
    plain = np.abs(LearnedDynamics(store, k=32, ridge=0.0).predict(probe, pa) - expect).max()
    robust = np.abs(LearnedDynamics(store, k=32, ridge=0.0, trim=3.0).predict(probe, pa)
                    - expect).max()
    assert robust < 1e-6 < 0.05 < plain
    with pytest.raises(ConfigError):
        LearnedDynamics(store, trim=-1.0)
