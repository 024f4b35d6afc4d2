"""The scalar fast paths of the nudge choice give the very doubles numpy's path gives.

The fast paths (states of at most ``SMALL_DIM`` values) replace numpy calls by plain Python in
the same order of operations; these tests hold them to bit-identical results against the
numpy path they replaced (still the path of larger states), with ``SMALL_DIM`` = 0 forcing it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from selfstab_ros.core import (
    Box,
    Metric,
    SafetyModel,
    SignStateChanges,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.core.strategies import LookaheadStrategy
from selfstab_ros.core.strategies import geometry as strategies
from selfstab_ros.core.strategies.geometry import _Geometry, _row_sum


@pytest.mark.parametrize('n', list(range(1, 41)) + [64, 127, 128])
def test_row_sum_is_numpy_add_reduce(n):
    rng = np.random.default_rng(n)
    rows = rng.normal(size=(200, n)) * rng.choice([1e-9, 1.0, 1e9], size=(200, n))
    for row, expected in zip(rows, np.abs(rows).sum(axis=-1)):
        assert _row_sum(np.abs(row).tolist()) == expected
    for row, expected in zip(rows, (rows * rows).sum(axis=-1)):
        assert _row_sum((row * row).tolist()) == expected


def model(dim: int, p: float, weights: bool, rng: np.random.Generator) -> SafetyModel:
    """A continuous model of ``dim`` attributes with a random Omega."""
    names = [f'x{i}' for i in range(dim)]
    metric = Metric(p, tuple(rng.uniform(0.1, 3.0, dim).tolist()) if weights else None)
    out = SafetyModel.empty(['a0', 'a1', 'a2', 'a3', 'a4'], Box.from_bounds([-4] * dim, [4] * dim),
                            Box.from_bounds([-1] * dim, [1] * dim), metric,
                            SignStateChanges.for_attributes(names, 1e-3))
    actions = rng.integers(0, 5, size=300)
    out.omega.record_many(actions, rng.normal(size=(300, dim)) * 0.2)
    out.visited.add_many(rng.uniform(-1, 1, size=(200, dim)))
    return out


CASES = [(dim, p, w) for dim in (1, 2, 3, 5, 8) for p in (1.0, 2.0, math.inf)
         for w in (False, True)]


@pytest.mark.parametrize(('dim', 'p', 'weights'), CASES)
def test_greedy_sigma_and_lookahead_match_the_numpy_path(dim, p, weights, monkeypatch):
    rng = np.random.default_rng(dim * 10 + int(weights))
    m = model(dim, p, weights, rng)
    fast, fast_look = _Geometry(m), LookaheadStrategy(m)
    monkeypatch.setattr(strategies, 'SMALL_DIM', 0)
    slow, slow_look = _Geometry(m), LookaheadStrategy(m)
    assert fast.fast and not slow.fast and fast.scalar == (fast.vectors.size <= 16)
    allowed = m.omega.achievable()
    some = allowed.copy()
    some[::2] = False
    one_off = np.ones_like(allowed)  # exactly one change disallowed: the in-place path's int
    one_off[len(one_off) // 2] = False
    for _ in range(150):
        state = rng.uniform(-4, 4, dim) * rng.choice([1e-7, 1.0], dim)
        target = rng.uniform(-1, 1, dim)
        for mask in (allowed, some, one_off, np.zeros_like(allowed)):
            assert fast.greedy_sigma(state, target, mask) == slow.greedy_sigma(state, target,
                                                                                mask)
        assert fast_look.choose(state, target) == slow_look.choose(state, target)
        near = target + rng.normal(size=dim) * 1e-7  # only the infinitesimal step helps
        assert fast.greedy_sigma(near, target, allowed) == slow.greedy_sigma(near, target,
                                                                              allowed)


@pytest.mark.parametrize('strategy', ['greedy', 'lookahead'])
def test_recoveries_are_the_same_decisions(strategy, monkeypatch):
    rng = np.random.default_rng(7)
    m = model(8, 1.0, False, rng)
    fast = Stabilizer(m, StabilizerConfig(strategy=strategy))
    monkeypatch.setattr(strategies, 'SMALL_DIM', 0)
    slow = Stabilizer(m, StabilizerConfig(strategy=strategy))
    means = dict(zip(*(a.tolist() for a in m.omega.mean_changes())))
    nudges = 0
    for _ in range(20):
        state = rng.uniform(-3, 3, 8)
        for _ in range(30):
            a, b = fast.step(state), slow.step(state)
            assert a == b
            if a.action is None:
                break
            nudges += 1
            state = state + np.asarray(means[a.action]) + rng.normal(size=8) * 0.01
    assert nudges > 50, nudges  # the recoveries ran, nudging


def test_lookahead_nudges_carry_omegas_own_wilson_bound_and_equal_nudge():
    """The bound cache and the fast Nudge give what Omega and Nudge(...) give, also when full."""
    from selfstab_ros.core.omega import wilson_lower_bound
    from selfstab_ros.core.strategies import Nudge
    from selfstab_ros.core.strategies.geometry import _nudge
    rng = np.random.default_rng(3)
    m = model(8, 2.0, True, rng)
    look = LookaheadStrategy(m)
    seen = set()
    for i in range(300):
        if i == 150:  # a full cache is emptied, not grown
            look._confidence.update({(-k, 0): 0.0 for k in range(4096 - len(look._confidence))})
        nudge = look.choose(rng.uniform(-4, 4, 8), rng.uniform(-1, 1, 8))
        n = int(m.omega.transitions[nudge.action])
        c = int(m.omega.counts[nudge.action, nudge.sigma])
        assert nudge == Nudge(nudge.action, nudge.sigma, c / n, wilson_lower_bound(c, n))
        assert type(nudge) is Nudge and hash(nudge) == hash(Nudge(*dataclasses.astuple(nudge)))
        seen.add((c, n))
        assert len(look._confidence) <= 4096
    assert len(seen) > 3 and len(look._confidence) < 4096  # emptied once, refilled
    assert _nudge(1, 2, 0.5, 0.25, True) == Nudge(1, 2, 0.5, 0.25, keeps_nominal=True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        _nudge(1, 2, 0.5, 0.25).action = 0  # type: ignore[misc]
