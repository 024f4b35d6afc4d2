"""Minimal intervention (the nominal kept when it is as good) and the refitted, nonlinear model."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.core.strategies.plan import PlannerConfig, PlanStrategy
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Kind
from selfstab_ros.worlds.holonomic import ACTIONS

from .test_planner import HOLONOMIC, linear_store

WEST, EAST = ACTIONS.index('west'), ACTIONS.index('east')
#: just outside Z (|x| <= 1), already moving back at the commanded 0.5 m/s
HEADING_BACK = np.array([1.2, 0.0, -0.5, 0.0])
ETA = np.array([1.0, 0.0, 0.0, 0.0])


def _plan(**options):
    _, model, store = HOLONOMIC
    return model, PlanStrategy(model, transitions=store, horizon=2, hold=3, **options)


def test_a_nominal_heading_back_into_z_is_kept_and_is_no_override():
    model, plan = _plan(nominal_margin=0.05)
    nudge = plan.choose_with_nominal(HEADING_BACK, ETA, WEST)
    assert nudge.keeps_nominal and nudge.action == WEST
    assert plan.last_plan.kept_nominal and plan.last_plan.nominal == WEST
    assert plan.last_plan.nominal_cost <= plan.last_plan.cost + 0.05 or (
        plan.last_plan.nominal_cost < 1.0)
    stab = Stabilizer(model, StabilizerConfig(strategy='lookahead'), strategy=plan)
    d = stab.step(HEADING_BACK, WEST)
    assert d.mode is Mode.NOMINAL and d.action == WEST and d.recovering
    assert stab.nominals_kept == 1 and stab.total_nudges == 0 and d.nudges == 0
    # through the node's rule: the nominal's own payload is published, no nudge counted
    arbiter = Arbiter(ArbiterConfig(trigger='paired'), Stabilizer(
        model, StabilizerConfig(strategy='lookahead'), strategy=_plan(nominal_margin=0.05)[1]))
    arbiter.set_active(True, 'active')
    command = arbiter.step(HEADING_BACK, WEST, payload='the policy says west')
    assert command.kind is Kind.NOMINAL and command.payload == 'the policy says west'
    assert arbiter.nudges == 0 and 'nominal kept' in command.reason


def test_a_nominal_pushing_further_out_is_overridden():
    model, plan = _plan(nominal_margin=0.05)
    nudge = plan.choose_with_nominal(HEADING_BACK, ETA, EAST)
    assert not nudge.keeps_nominal and nudge.action != EAST
    assert not plan.last_plan.kept_nominal
    assert plan.last_plan.nominal_cost > plan.last_plan.cost + 0.05
    stab = Stabilizer(model, StabilizerConfig(strategy='lookahead'), strategy=plan)
    d = stab.step(HEADING_BACK, EAST)
    assert d.mode is Mode.NUDGE and d.action == plan.last_plan.actions[0]
    assert stab.nominals_kept == 0 and stab.total_nudges == 1


def test_without_a_margin_or_a_nominal_every_nudge_step_overrides():
    model, plan = _plan()
    assert plan.choose_with_nominal(HEADING_BACK, ETA, WEST) == plan.choose(HEADING_BACK, ETA)
    stab = Stabilizer(model, StabilizerConfig(strategy='lookahead'), strategy=plan)
    assert stab.step(HEADING_BACK, WEST).mode is Mode.NUDGE
    # an index outside the model's actions (the nominal is no action): plain planning
    _, kept = _plan(nominal_margin=10.0)
    assert not kept.choose_with_nominal(HEADING_BACK, ETA, len(ACTIONS)).keeps_nominal
    with pytest.raises(ConfigError):
        PlannerConfig(nominal_margin=-1.0)
    with pytest.raises(ConfigError):
        PlannerConfig(horizon=2, refit_depth=2)


def test_strategies_that_ignore_the_nominal_decide_exactly_as_before():
    _, model, _ = HOLONOMIC
    rng = np.random.default_rng(3)
    for name in ('greedy', 'lookahead'):
        with_nominal = Stabilizer(model, StabilizerConfig(strategy=name, nudge_period=2))
        without = Stabilizer(model, StabilizerConfig(strategy=name, nudge_period=2))
        for _ in range(40):
            s = np.concatenate([rng.uniform(-2.5, 2.5, 2), rng.uniform(-1, 1, 2)])
            assert with_nominal.step(s, int(rng.integers(0, len(ACTIONS)))) == without.step(s)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 2), st.integers(1, 3))
def test_refitting_linear_dynamics_changes_nothing(seed, refit_depth, hold):
    """Every refit of an exact linear system is the same fit: the costs must not move."""
    rng = np.random.default_rng(seed)
    a_mat = np.eye(2) + 0.05 * rng.normal(size=(2, 2))
    b_vecs = 0.2 * rng.normal(size=(3, 2))
    store = linear_store(a_mat, b_vecs, n=3000, seed=seed)
    model = _line_model(dim=2)
    state = rng.uniform(-1, 1, 2)
    one = PlanStrategy(model, transitions=store, horizon=3, hold=hold, ridge=0.0, k=24)
    refit = PlanStrategy(model, transitions=store, horizon=3, hold=hold, ridge=0.0, k=24,
                         refit_depth=refit_depth)
    fit = one.local_model().around(state)
    costs, terminal, _ = one._rollout(fit, state)
    costs2, terminal2, _ = refit._rollout_refit(refit.local_model(), fit, state)
    np.testing.assert_allclose(costs2, costs, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(terminal2, terminal, rtol=1e-6, atol=1e-6)


def _bent(x, u):
    """A known nonlinear system: an action's effect on x grows with x squared."""
    return x + u * (0.05 + 0.15 * x * x)


def _line_model(dim=1):
    names = ('x', 'v')[:dim]
    legit = Box((-10.0,) * dim, (10.0,) * dim)
    # Z far to the right: d_Z at the horizon is 5 - x, i.e. it reads the predicted x
    safe = Box((5.0,) + (-math.inf,) * (dim - 1), (math.inf,) * dim)
    changes = SignStateChanges.for_attributes(names, dead_band=1e-6)
    return SafetyModel.empty(('minus', 'none', 'plus'), legit, safe,
                             Metric(1.0, (1.0,) + (0.0,) * (dim - 1)), changes,
                             state_names=names)


def test_refitting_along_the_rollout_predicts_a_nonlinear_system_better():
    rng = np.random.default_rng(0)
    n = 6000
    s = rng.uniform(-2.2, 2.2, n)
    a = rng.integers(0, 3, n)
    store = TransitionStore(1, 3, capacity=n, seed=0)
    store.add_many(s[:, None], a, _bent(s, a - 1.0)[:, None])
    model = _line_model()
    errors = {}
    for depth in (0, 2):
        plan = PlanStrategy(model, transitions=store, horizon=3, hold=3, k=32,
                            refit_depth=depth)
        err = []
        for x0 in (-1.6, -1.2, -0.8, -0.4, 0.0):
            plan.choose(np.array([x0]), np.array([5.0]))
            seq = plan.last_plan.actions
            assert seq == (2, 2, 2)  # full right: the only way towards x >= 5
            x = x0
            for action in seq:
                for _ in range(3):
                    x = _bent(x, action - 1.0)
            err.append(abs((5.0 - plan.last_plan.terminal_distance) - x))
        errors[depth] = float(np.mean(err))
    # one fit around the start extrapolates its slope 9 steps; refits follow the curve
    assert errors[2] < 0.25 * errors[0], errors
    assert errors[2] < 0.3, errors


@pytest.mark.parametrize('between, tail', [('hold', 0), ('behaviour', 2)])
def test_refits_with_the_behaviour_rows_plan_and_keep_the_nominal(between, tail):
    """The refit path with the behaviour's fits (between, tail, the nominal's rollout)."""
    model, plan = _plan(nominal_margin=0.05, nominal_rollout='behaviour', refit_depth=1,
                        between=between, tail=tail)
    kept = plan.choose_with_nominal(HEADING_BACK, ETA, WEST)
    assert kept.keeps_nominal and plan.last_plan.kept_nominal
    away = plan.choose_with_nominal(HEADING_BACK, ETA, EAST)
    assert not away.keeps_nominal and away.action == plan.last_plan.actions[0] != EAST
    assert math.isfinite(plan.last_plan.cost) and plan.fallbacks == 0
