"""Benchmark: one ``plan`` decision with 10^6 recorded transitions, beside ``lookahead``'s.

An 8-D lander-shaped model (4 actions; Z bounds only x, as in the lander experiment), a store of
recorded transitions (s, a, s') along random-walk trajectories through [-1, 1]^8 with a
state-dependent linear effect per action, and queries outside Z near recorded states. Both
strategies answer the same queries in the same process; the table gives the median and p99 of
one ``choose`` call, and the one-off cost of building the local model's KD-tree.

Then one ``shield`` decision beside ``plan``'s (:func:`lander_rows`): the shipped gym lander
model and its recorded transitions, Z = |x| <= 0.2, queries at its recorded in-flight states
outside Z moved a little; the shield as the node builds it from
``config/supervisor_lander.yaml`` (every decision rolls its backups out ``shield.horizon``
steps), ``plan`` and ``plan-mi`` with lander-eval's settings. There the build column is the
one-off fit (global model, LQR) or the KD-tree.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from selfstab_ros.benchmarks.core_decision import random_walks
from selfstab_ros.core import Box, Metric, SafetyModel, SignStateChanges
from selfstab_ros.core.strategies import LookaheadStrategy
from selfstab_ros.core.strategies.plan import PlanStrategy
from selfstab_ros.core.transitions import TransitionStore

DIM, N_ACTIONS = 8, 4


def lander_like(n: int, seed: int = 0) -> tuple[SafetyModel, TransitionStore]:
    """Return an 8-D model (Z: |x0| <= 0.2) and a store of n state-dependent transitions."""
    rng = np.random.default_rng(seed)
    names = [f'x{i}' for i in range(DIM)]
    legit = Box.from_bounds([-2.0] * DIM, [2.0] * DIM)
    safe = Box.from_bounds([-0.2] + [-2.0] * (DIM - 1), [0.2] + [2.0] * (DIM - 1))
    metric = Metric(1.0, tuple(1.0 if i == 0 else 0.0 for i in range(DIM)))
    model = SafetyModel.empty([f'a{i}' for i in range(N_ACTIONS)], legit, safe, metric,
                              SignStateChanges.for_attributes(names, 1e-3))
    states = random_walks(n, rng)
    actions = rng.integers(0, N_ACTIONS, n)
    jac = 0.02 * rng.normal(size=(N_ACTIONS, DIM, DIM))
    bias = 0.02 * rng.normal(size=(N_ACTIONS, DIM))
    deltas = bias[actions] + np.einsum('nd,nde->ne', states, jac[actions])
    deltas += 0.002 * rng.normal(size=deltas.shape)
    header = {'capacity': n, 'seen': n, 'seed': seed}
    store = TransitionStore.from_arrays(DIM, N_ACTIONS, header, {
        'transition_states': states, 'transition_actions': actions,
        'transition_next': states + deltas})
    model.omega.record_many(actions[:20_000], deltas[:20_000])
    return model, store


def _time(fn: Any, queries: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wall and process-CPU milliseconds of each call.

    CPU time leaves out preemption by the other jobs of a shared machine; wall time includes it.
    """
    wall, cpu = np.empty(len(queries)), np.empty(len(queries))
    for i, q in enumerate(queries):
        c0, t0 = time.process_time(), time.perf_counter()
        fn(q, target)
        wall[i], cpu[i] = time.perf_counter() - t0, time.process_time() - c0
    return wall * 1e3, cpu * 1e3


def run(n: int, queries: int, horizon: int, seed: int) -> list[dict[str, Any]]:
    """Time lookahead and plan (exact and eps = 1 neighbours) on the same queries.

    Also with eps 1: plan refitting around the first block's predicted states
    (``refit_depth`` 1), and plan given a nominal to keep or override (minimal intervention,
    the nominal predicted by the recorded behaviour, or by a model of the nominal policy
    holding 20 000 recorded (state, action) pairs).
    """
    model, store = lander_like(n, seed)
    rng = np.random.default_rng(seed + 1)
    plan = PlanStrategy(model, transitions=store, horizon=horizon)
    t0 = time.perf_counter()
    local = plan.local_model()
    build = time.perf_counter() - t0
    look = LookaheadStrategy(model)
    refit = PlanStrategy(model, transitions=store, horizon=horizon, refit_depth=1)
    nominal = PlanStrategy(model, transitions=store, horizon=horizon, nominal_margin=0.0,
                           nominal_rollout='behaviour')
    policy = PlanStrategy(model, transitions=store, horizon=horizon, nominal_margin=0.0,
                          nominal_rollout='policy')
    for other in (refit, nominal, policy):
        other._local = local  # the same index (building one takes seconds at 10^6)
    # the nominal policy: a fixed linear rule over the recorded states, 20 000 pairs of it
    rule = rng.normal(size=(DIM, N_ACTIONS))
    for s in store.states[rng.choice(len(store), 20_000)]:
        policy.record_nominal(s, int(np.argmax(s @ rule)))

    def with_nominal(q: np.ndarray, t: np.ndarray) -> Any:
        return nominal.choose_with_nominal(q, t, 0)

    def with_policy(q: np.ndarray, t: np.ndarray) -> Any:
        return policy.choose_with_nominal(q, t, 0)
    # A robot pushed out of Z is still near where it (or training) has been: queries are
    # recorded states outside Z, moved a little (0.01 per attribute).
    outside = np.flatnonzero(np.abs(store.states[:, 0]) > 0.3)
    qs = store.states[rng.choice(outside, queries)] + rng.normal(0, 0.01, (queries, DIM))
    target = np.zeros(DIM)
    for q in qs[:20]:  # warm-up: caches, lazy imports
        plan.choose(q, target)
        look.choose(q, target)
        refit.choose(q, target)
        with_nominal(q, target)
        with_policy(q, target)
    rows: list[dict[str, Any]] = []
    for name, choose, eps in (('lookahead', look.choose, 0.0), ('plan', plan.choose, 0.0),
                              ('plan', plan.choose, 1.0),
                              ('plan refit 1', refit.choose, 1.0),
                              ('plan + nominal', with_nominal, 1.0),
                              ('plan + policy model', with_policy, 1.0)):
        if local is not None:
            local.eps = eps  # the same index; eps only changes the queries
        wall, cpu = _time(choose, qs, target)
        rows.append({'strategy': name if name == 'lookahead' else f'{name} (eps {eps:g})',
                     'transitions': n, 'horizon': 1 if name == 'lookahead' else horizon,
                     'sequences': N_ACTIONS if name == 'lookahead' else N_ACTIONS ** horizon,
                     'p50_ms': float(np.percentile(wall, 50)),
                     'p99_ms': float(np.percentile(wall, 99)),
                     'cpu_p50_ms': float(np.percentile(cpu, 50)),
                     'cpu_p99_ms': float(np.percentile(cpu, 99)),
                     'build_s': 0.0 if name == 'lookahead' else build})
    fallbacks = plan.fallbacks + refit.fallbacks + nominal.fallbacks + policy.fallbacks
    if fallbacks:
        print(f'warning: {fallbacks} plan decisions fell back to lookahead', file=sys.stderr)
    return rows


def lander_rows(queries: int, seed: int, lam: float = 0.2) -> list[dict[str, Any]]:
    """Time the shield, plan and plan-mi on the shipped gym lander model (same queries).

    The shield decides as in the node (a recovery begun at the query, the nominal noop given
    to keep or override; with ``shield.keep_nominal`` its model of the nominal holds the
    store's recorded actions, and a decision rolls that out before the backups); plan-mi is
    given the same nominal.
    """
    import dataclasses

    from selfstab_ros.experiments import lander_eval as le
    from selfstab_ros.experiments.lander import models_dir, safe_region

    loaded = SafetyModel.load(models_dir() / 'lander_gym_safety.npz')
    model = loaded.with_regions(safe=safe_region(lam, loaded.legitimate))
    store = model.transitions
    names = list(model.state_names)
    x, y = names.index('x'), names.index('y')
    legs = [names.index('leg1'), names.index('leg2')]
    t0 = time.perf_counter()
    shield = le.lander_supervision(model, lam, **le.SHIELD_SETTINGS).new_stabilizer().strategy
    shield_build = time.perf_counter() - t0
    # the shipped file's shield.keep_nominal flipped: both settings in the same run
    other = le.lander_supervision(model, lam, **le.SHIELD_SETTINGS, **{
        'shield.keep_nominal': not shield.config.keep_nominal}).new_stabilizer().strategy
    for strategy in (shield, other):
        if strategy.records_nominal:  # the recorded actions stand in for the nominal's record
            for state, action in zip(store.states, store.actions):
                strategy.record_nominal(state, int(action))
    plan = PlanStrategy(model, transitions=store, config=le.LANDER_PLANNER)
    t0 = time.perf_counter()
    local = plan.local_model()
    plan_build = time.perf_counter() - t0
    mi = PlanStrategy(model, transitions=store, config=dataclasses.replace(
        le.LANDER_PLANNER, nominal_margin=le.EvalConfig().plan_margin,
        nominal_rollout='behaviour'))
    mi._local = local  # the same index
    rng = np.random.default_rng(seed + 2)
    s = store.states
    flying = np.flatnonzero((np.abs(s[:, x]) > lam + 0.05) & (s[:, y] > 0.1)
                            & np.all(s[:, legs] < 0.5, axis=1))
    qs = s[rng.choice(flying, queries)].copy()
    qs[:, :4] += rng.normal(0, 0.01, (queries, 4))  # x, y, vx, vy moved a little
    idle = list(model.actions).index('noop')

    def decider(strategy: Any) -> Any:
        def decide(q: np.ndarray, t: np.ndarray) -> Any:
            strategy.begin(q, t)
            return strategy.choose_with_nominal(q, t, idle)
        return decide
    shield_decision, other_decision = decider(shield), decider(other)

    def mi_decision(q: np.ndarray, t: np.ndarray) -> Any:
        return mi.choose_with_nominal(q, t, idle)
    target = np.zeros(model.dim)
    for q in qs[:20]:  # warm-up
        shield_decision(q, target)
        other_decision(q, target)
        plan.choose(q, target)
        mi_decision(q, target)
    cfg = shield.config
    backups = len(shield.plain) + 1 + cfg.samples
    rows: list[dict[str, Any]] = []
    def label(s: Any) -> str:
        keeps = 'keep_nominal' if s.config.keep_nominal else 'no keep_nominal'
        shipped = ', shipped' if s is shield else ''
        return f'shield, lander ({cfg.horizon} steps, {keeps}{shipped})'
    for name, choose, horizon, sequences, build in (
            (label(shield), shield_decision, cfg.horizon, backups, shield_build),
            (label(other), other_decision, cfg.horizon, backups, shield_build),
            ('plan, lander', plan.choose, plan.config.horizon,
             N_ACTIONS ** plan.config.horizon, plan_build),
            ('plan-mi, lander', mi_decision, plan.config.horizon,
             N_ACTIONS ** plan.config.horizon, plan_build)):
        wall, cpu = _time(choose, qs, target)
        rows.append({'strategy': name, 'transitions': len(store), 'horizon': horizon,
                     'sequences': sequences, 'p50_ms': float(np.percentile(wall, 50)),
                     'p99_ms': float(np.percentile(wall, 99)),
                     'cpu_p50_ms': float(np.percentile(cpu, 50)),
                     'cpu_p99_ms': float(np.percentile(cpu, 99)), 'build_s': build})
    return rows


def table_lines(rows: Sequence[dict[str, Any]], n: int, queries: int) -> list[str]:
    """Return the markdown table of ``run``'s rows, with its title line."""
    lines = [f'# plan vs lookahead: one decision, {n} recorded transitions ({DIM}-D, '
             f"{N_ACTIONS} actions; the lander rows: the shipped gym model's), {queries} "
             'queries outside Z',
             '| strategy | transitions | horizon | sequences / backups | p50 (ms) | p99 (ms) '
             '| CPU p50 (ms) | CPU p99 (ms) | build (s) |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r["strategy"]} | {r["transitions"]} | {r["horizon"]} | '
                     f'{r["sequences"]} | {r["p50_ms"]:.3f} | {r["p99_ms"]:.3f} | '
                     f'{r["cpu_p50_ms"]:.3f} | {r["cpu_p99_ms"]:.3f} | {r["build_s"]:.2f} |')
    return lines
