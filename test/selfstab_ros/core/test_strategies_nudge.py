"""The nudge a strategy returns: the greedy sigma (Algorithm 1, line 5) and Omega's evidence."""
from __future__ import annotations

import math

import numpy as np
import pytest

from selfstab_ros.core import Box, Metric, SafetyModel, SignStateChanges
from selfstab_ros.core.omega import wilson_lower_bound
from selfstab_ros.core.strategies import LookaheadStrategy, Nudge
from selfstab_ros.core.strategies.geometry import greedy_sigma, nudge_for


def model(dim: int, p: float, weights: bool, rng: np.random.Generator) -> SafetyModel:
    """A continuous model of ``dim`` attributes with a random Omega."""
    names = [f'x{i}' for i in range(dim)]
    metric = Metric(p, tuple(rng.uniform(0.1, 3.0, dim).tolist()) if weights else None)
    out = SafetyModel.empty(['a0', 'a1', 'a2', 'a3', 'a4'], Box.from_bounds([-4] * dim, [4] * dim),
                            Box.from_bounds([-1] * dim, [1] * dim), metric,
                            SignStateChanges.for_attributes(names, 1e-3))
    actions = rng.integers(0, 5, size=300)
    out.omega.record_many(actions, rng.normal(size=(300, dim)) * 0.2)
    return out


@pytest.mark.parametrize(('dim', 'p', 'weights'), [(d, p, w) for d in (1, 2, 8)
                                                   for p in (1.0, 2.0, math.inf)
                                                   for w in (False, True)])
def test_greedy_sigma_is_the_allowed_change_that_brings_the_state_nearest(dim, p, weights):
    rng = np.random.default_rng(dim * 10 + int(weights))
    m = model(dim, p, weights, rng)
    vectors = m.changes.vectors
    for _ in range(50):
        state, target = rng.uniform(-4, 4, dim), rng.uniform(-1, 1, dim)
        allowed = rng.random(len(vectors)) < 0.7
        sigma = greedy_sigma(m, state, target, allowed)
        here = m.metric.distance(state, target)
        after = m.metric.norm(state + vectors - target)
        helps = allowed & (after < here - 1e-12 * max(1.0, here))
        if helps.any():
            assert sigma is not None and allowed[sigma]
            assert after[sigma] == after[helps].min()
            assert sigma == int(np.flatnonzero(helps & (after == after[helps].min()))[0])
        elif sigma is not None:  # every full step overshoots: the direction decided
            assert allowed[sigma]
            assert m.metric.norm(state + 1e-6 * vectors[sigma] - target) < here


def test_no_allowed_change_or_no_helping_change_is_no_sigma():
    rng = np.random.default_rng(1)
    m = model(2, 1.0, False, rng)
    state = np.array([2.0, 0.0])
    assert greedy_sigma(m, state, state, np.ones(len(m.changes.vectors), bool)) is None
    assert greedy_sigma(m, state, np.zeros(2), np.zeros(len(m.changes.vectors), bool)) is None


def test_lookahead_nudges_carry_omegas_own_wilson_bound():
    rng = np.random.default_rng(3)
    m = model(8, 2.0, True, rng)
    look = LookaheadStrategy(m)
    seen = set()
    for _ in range(100):
        state, target = rng.uniform(-4, 4, 8), rng.uniform(-1, 1, 8)
        nudge = look.choose(state, target)
        n = int(m.omega.transitions[nudge.action])
        c = int(m.omega.counts[nudge.action, nudge.sigma])
        assert nudge == Nudge(nudge.action, nudge.sigma, c / n, wilson_lower_bound(c, n))
        assert nudge == nudge_for(m, nudge.action, state, target)
        actions, means = m.omega.mean_changes()
        predicted = m.metric.norm(state + means - target)
        assert nudge.action == int(actions[int(predicted.argmin())])
        seen.add(nudge.action)
    assert len(seen) > 1
