"""``selfstab experiment lander-eval``: is the shoved lander brought back into |x| <= lambda.

For each lander (Gymnasium LunarLander-v3, our PyBullet lander), perturbation scenario (the
demo's shoves; the sweep's gusts) and nominal policy (the shipped DQN, an early checkpoint of
it, the heuristic), the same episode seeds and perturbation draws are played RL-only and under
the supervisor with ``greedy``, ``lookahead``, ``plan``, ``plan-mi`` (minimal intervention, the
nominal predicted by the recorded behaviour), ``plan-pm`` (the nominal predicted by a learned
model of the nominal policy) and ``shield`` (long-horizon model predictive shielding: the
node's own arbiter built by ``prepare`` from ``config/supervisor_lander.yaml`` with ``strategy:
shield``, Z's lambda and the lock-step trigger, planning on the model's own recorded
transitions); on request also ``plan-mp`` (``plan-mi`` keeping the nominal only while it is
predicted to make progress toward Z), ``shield-replan`` and ``shield-hands-off`` (the shield
with ``shield.fault_response`` set to ``replan`` or ``hands_off``) and ``shield-override``
(the shield with ``shield.keep_nominal`` off: it overrides wherever a backup is predicted to
reach Z, the learned nominal not consulted). ``--fault`` plays the
stuck-engine scenario instead (:mod:`selfstab_ros.experiments.lander_fault`). Per cell: share
of excursions out of Z brought back inside, mean and p95 steps outside per excursion, crash %,
landed %, score; and the paired (same seeds) 95% bootstrap CIs of each supervised cell's
difference to RL-only. Below the table: how the excursions not brought back inside ended
(left L, crash, landed outside, time limit).

``plan`` plans on recorded transitions: a store filled by ε-greedy episodes of the nominal
policies under the same kind of perturbations, on seeds disjoint from the evaluation's
(standing in for the training logs a deployed model carries).

Outputs in ``--out`` (default ``out/lander_eval``): ``lander_eval.csv`` (one row per cell),
``lander_eval_episodes.csv``, ``lander_eval.md`` (the printed table) and ``lander_eval.png``.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.excursions import summarize as summarize_excursions
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.core.strategies.cost import SafetyTerm
from selfstab_ros.core.strategies.plan import PlannerConfig, PlanStrategy
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.experiments.lander import bootstrap_ci, models_dir, safe_region
from selfstab_ros.learning.lander_envs import (
    ACTIONS,
    ENV_KINDS,
    STATE_NAMES,
    apply_velocity_kick,
    heuristic_policy,
    legitimate_region,
    make_env,
)
from selfstab_ros.learning.lander_rollout import run_episode
from selfstab_ros.learning.mlp_policy import MlpPolicy
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare
from selfstab_ros.supervisor.arbiter import Arbiter
from selfstab_ros.supervisor.params import SupervisorParams

FloatArray = NDArray[np.float64]
Policy = Callable[[FloatArray], int]

POLICIES = ('dqn', 'early', 'heuristic')
STRATEGIES = ('rl-only', 'greedy', 'lookahead', 'plan', 'plan-mi', 'plan-pm', 'shield')
#: Also known, not in the default run (nor the demo's): ``plan-mp``, ``plan-mi`` that keeps the
#: nominal only while its rollout is predicted to end closer to Z (``nominal_progress``), and
#: ``shield-replan`` and ``shield-hands-off``, the shield with either fault response, and
#: ``shield-override``, the shield that does not keep a nominal predicted to come back.
ALL_STRATEGIES = (*STRATEGIES, 'plan-mp', 'shield-replan', 'shield-hands-off',
                  'shield-override')
#: How an excursion not brought back inside ended (:func:`endings`).
ENDINGS = ('left', 'crash', 'landed', 'timeout')
BOOTSTRAP = 2000


@dataclass(frozen=True)
class Scenario:
    """A perturbation schedule of lateral velocity kicks (observation units of vx).

    Attributes:
        name: ``shoves`` or ``gusts``.
        first_step: the step of a first, fixed-size kick (0: none).
        first_kick: its magnitude; the sign is drawn per episode.
        probability: then, per step, the chance of a random kick...
        low, high: ...of magnitude U(low, high), random sign.

    """

    name: str
    first_step: int
    first_kick: float
    probability: float
    low: float
    high: float


#: The demo's: a 20 N s shove at step 20 (0.8 in vx units on both landers), then random shoves
#: of 3-8 N s (0.12-0.32) with probability 0.02 per step. The sweep's gusts: 0.01 per step,
#: |kick| U(0.2, 0.5). ``none``: no perturbation (the paper's Fig. 2); not in the default run.
SCENARIOS = {
    'shoves': Scenario('shoves', 20, 0.8, 0.02, 0.12, 0.32),
    'gusts': Scenario('gusts', 0, 0.0, 0.01, 0.2, 0.5),
    # the paper's Fig. 2 setting: the constraint alone, no perturbation
    'none': Scenario('none', 0, 0.0, 0.0, 0.0, 0.0),
}


class Perturber:
    """One episode's kicks, drawn from its own seeded generator (same seed, same kicks).

    Duck-types ``Gust.maybe_apply(env, rng)`` for :func:`run_episode`; the ``rng`` it is given
    is ignored so that the schedule does not depend on anything else drawing from it.
    """

    def __init__(self, scenario: Scenario, seed: int) -> None:
        """Start the schedule at step 0."""
        self.scenario = scenario
        self.rng = np.random.default_rng(seed)
        self.step = 0

    def maybe_apply(self, env: Any, rng: np.random.Generator | None = None) -> float:
        """Kick the lander if the schedule says so this step; return the kick (0.0: none)."""
        sc = self.scenario
        self.step += 1
        sign = float(self.rng.choice((-1.0, 1.0)))
        draw = self.rng.random()
        size = float(self.rng.uniform(sc.low, sc.high))
        if sc.first_step and self.step == sc.first_step:
            kick = sign * sc.first_kick
        elif draw < sc.probability:
            kick = sign * size
        else:
            return 0.0
        apply_velocity_kick(env, kick)
        return kick


@dataclass(frozen=True)
class EvalConfig:
    """The supervisor settings per strategy (documented in docs/lander.md).

    Attributes:
        lam: lambda of Z: |x| <= lambda.
        nu_baseline: nudge period of ``greedy`` and ``lookahead`` (the shipped 10).
        hysteresis_baseline: their exit hysteresis (the shipped 3).
        nu_plan: nudge period of ``plan`` (it replans at every nudge; the nominal acts in
            between); ``LANDER_PLANNER.hold`` matches it.
        hysteresis_plan: its exit hysteresis.
        planner: the planner's parameters.
        plan_margin: ``plan-mi`` (minimal intervention): ``plan`` that keeps the nominal when
            the nominal, then the recorded behaviour, is predicted to cost at most this much
            more than the best plan (or to end inside Z); ``plan-pm`` uses it too.
        pm_rollout: ``plan-pm``'s prediction of the nominal: ``policy`` (the nominal's action
            for one block, then a learned model of the nominal policy, its k nearest recorded
            (state, action) pairs' majority) or ``behaviour`` (as ``plan-mi``).
        pm_k: the policy model's k.
        pm_capacity: the most (state, action) pairs the policy model keeps (the recent ones).

    """

    lam: float = 0.2
    nu_baseline: int = 10
    hysteresis_baseline: int = 3
    nu_plan: int = 4
    hysteresis_plan: int = 1
    planner: PlannerConfig = field(default_factory=lambda: LANDER_PLANNER)
    plan_margin: float = 0.2
    pm_rollout: str = 'policy'
    pm_k: int = 5
    pm_capacity: int = 20_000


#: The lander's planner: 3 decisions of 4 steps each (0.24 s of flight) on a local linear fit
#: of 32 neighbours; the safety terms keep the planned sequences from tilting the lander over,
#: diving, climbing away, or reaching the episode's |x| >= 1 end. Chosen by small runs
#: (30 episodes, gym, seeds 30000..) before the full run (docs/lander.md).
LANDER_PLANNER = PlannerConfig(
    horizon=3, hold=4, k=32, path_weight=0.5,
    safety_terms=(SafetyTerm('angle', -0.4, 0.4, 5.0), SafetyTerm('vy', -0.6, math.inf, 5.0),
                  SafetyTerm('x', -0.9, 0.9, 50.0), SafetyTerm('y', -math.inf, 1.2, 10.0)))


#: The supervisor's lander parameter file: its ``metric``/``metric_weights`` are lander-eval's.
LANDER_PARAMS = 'config/supervisor_lander.yaml'
#: What makes the shipped file run the shield (its ``shield.*`` block stays the file's): a
#: decision at every control step, control handed back at the first state inside Z.
SHIELD_SETTINGS: dict[str, Any] = {'strategy': 'shield', 'nudge_period': 1,
                                   'exit_hysteresis': 1}
#: The strategies built by ``prepare`` from the shipped parameter file (the node's setup), with
#: the parameters each changes.
FROM_PARAMS: dict[str, dict[str, Any]] = {
    'shield': SHIELD_SETTINGS,
    'shield-replan': {**SHIELD_SETTINGS, 'shield.fault_response': 'replan'},
    'shield-hands-off': {**SHIELD_SETTINGS, 'shield.fault_response': 'hands_off'},
    'shield-override': {**SHIELD_SETTINGS, 'shield.keep_nominal': False}}


def lander_params() -> SupervisorParams:
    """Return the parameters the lander's supervisor node gets (:data:`LANDER_PARAMS`).

    Raises:
        ResourceNotFoundError: the file is nowhere; ConfigError: it is not a valid one.

    """
    return supervisor_params.load_params_file(resources.find(LANDER_PARAMS))[0]


def prepare_lander(model: SafetyModel, env: Any, lam: float) -> SafetyModel:
    """Return ``model`` with L from the env, Z = |x| <= lam and the node's distance.

    The distance is what the supervisor node's :data:`LANDER_PARAMS` make of the model
    (``metric``, ``metric_weights``: x only), through the node's own
    :func:`selfstab_ros.supervisor.prepare.model_metric`, so greedy picks the targets the node
    picks.
    """
    legit = legitimate_region(env)
    p = lander_params()
    metric = prepare.model_metric(model, p.metric, p.metric_weights)
    return model.with_regions(legitimate=legit, safe=safe_region(lam, legit), metric=metric)


def lander_model(env: Any, env_kind: str, lam: float) -> SafetyModel:
    """Return the shipped safety model prepared by :func:`prepare_lander`."""
    return prepare_lander(SafetyModel.load(models_dir() / f'lander_{env_kind}_safety.npz'),
                          env, lam)


def load_policy(env: Any, env_kind: str, name: str) -> Policy:
    """Return a nominal policy: ``dqn`` (shipped), ``early`` (120k-step checkpoint), heuristic."""
    if name == 'dqn':
        return MlpPolicy.load(models_dir() / f'lander_{env_kind}_dqn.npz')
    if name == 'early':
        return MlpPolicy.load(models_dir() / f'lander_{env_kind}_dqn_early.npz')
    if name == 'heuristic':
        return heuristic_policy(env)
    raise ConfigError(f'unknown policy {name!r}; choose from {list(POLICIES)}')


def record_transitions(env: Any, policies: Sequence[Policy], scenario: Scenario, *,
                       episodes: int, seed: int, epsilon: float = 0.3,
                       capacity: int = 200_000) -> TransitionStore:
    """Fill a store from ε-greedy episodes of the policies (in turn) under the scenario."""
    store = TransitionStore(len(STATE_NAMES), len(ACTIONS), capacity=capacity, seed=seed)
    rng = np.random.default_rng(seed)
    for ep in range(episodes):
        policy = policies[ep % len(policies)]
        kicks = Perturber(scenario, seed + 100_000 + ep)
        obs, _ = env.reset(seed=seed + ep)
        s = np.asarray(obs, dtype=np.float64)
        states, actions, nexts = [], [], []
        for _ in range(1000):
            kicked = kicks.maybe_apply(env) != 0.0
            a = int(rng.integers(0, len(ACTIONS))) if rng.random() < epsilon else policy(s)
            obs, _, terminated, truncated, _ = env.step(a)
            s2 = np.asarray(obs, dtype=np.float64)
            if not kicked:  # a kicked step says nothing about the action (cf. robust fits)
                states.append(s)
                actions.append(a)
                nexts.append(s2)
            s = s2
            if terminated or truncated:
                break
        store.add_many(np.asarray(states), np.asarray(actions), np.asarray(nexts))
    return store


def lander_supervision(model: SafetyModel, lam: float, **changes: Any) -> prepare.Supervision:
    """Return the node's supervision of :data:`LANDER_PARAMS` over ``model`` for lambda ``lam``.

    What ``prepare.from_params_file`` builds from the shipped file, with Z's bounds set to
    ``|x| <= lam``, the lock-step (``paired``) trigger the episodes step with, and
    ``changes`` (parameter name -> value, e.g. ``strategy``).
    """
    path = resources.find(LANDER_PARAMS)
    params, flat = supervisor_params.load_params_file(path)
    inf = math.inf
    bounds = {'safe_low': (-lam, *[-inf] * (model.dim - 1)),
              'safe_high': (lam, *[inf] * (model.dim - 1))}
    params = params.replace({**bounds, 'trigger': 'paired', **changes})
    return prepare.build(params, model, lambda name, default, _: flat.get(name, default))


def make_stabilizer(strategy: str, model: SafetyModel, store: TransitionStore | None,
                    cfg: EvalConfig) -> Stabilizer | Arbiter | None:
    """Return the supervisor of a strategy (None for RL-only).

    The strategies of :data:`FROM_PARAMS` come as the node's :class:`Arbiter`, built from the
    shipped parameter file (:func:`lander_supervision`); the others as a bare stabilizer that
    :func:`play` runs under the lander's lock-step arbiter.
    """
    if strategy == 'rl-only':
        return None
    if strategy in FROM_PARAMS:
        return lander_supervision(model, cfg.lam, **FROM_PARAMS[strategy]).new_arbiter()
    if strategy in ('plan', 'plan-mi', 'plan-pm', 'plan-mp'):
        planner = cfg.planner
        if strategy in ('plan-mi', 'plan-mp'):
            planner = dataclasses.replace(planner, nominal_margin=cfg.plan_margin,
                                          nominal_rollout='behaviour',
                                          nominal_progress=(strategy == 'plan-mp'
                                                            or planner.nominal_progress))
        elif strategy == 'plan-pm':
            planner = dataclasses.replace(planner, nominal_margin=cfg.plan_margin,
                                          nominal_rollout=cfg.pm_rollout, policy_k=cfg.pm_k,
                                          policy_capacity=cfg.pm_capacity)
        plan = PlanStrategy(model, transitions=store, config=planner)
        return Stabilizer(model, StabilizerConfig(strategy='lookahead', nudge_period=cfg.nu_plan,
                                                  exit_hysteresis=cfg.hysteresis_plan),
                          strategy=plan)
    return Stabilizer(model, StabilizerConfig(strategy=strategy, nudge_period=cfg.nu_baseline,
                                              exit_hysteresis=cfg.hysteresis_baseline))


def episode_kicks(scenario: Scenario, seed: int) -> Perturber:
    """Return the kicks of the evaluated episode ``seed`` (the same for every strategy)."""
    return Perturber(scenario, seed + 7919)


def play(env: Any, policy: Policy, stabilizer: Stabilizer | Arbiter | None,
         scenario: Scenario, seed: int, model: SafetyModel,
         starts: bool = False) -> dict[str, Any]:
    """Play one episode; return its row (score, outcome, the core's excursions out of Z).

    ``stabilizer``: a bare stabilizer (run under the lander's lock-step arbiter), a
    configured arbiter, or None (RL-only). An excursion that a kick ends (``superseded``: the
    kicked state starts a new one) is neither back inside nor not, as in the demo:
    ``excursions`` counts the others (judged). ``starts``: the row's ``starts`` holds each
    judged excursion's first state and whether it came back (for :func:`check_cell`).
    """
    arbiter = stabilizer if isinstance(stabilizer, Arbiter) else None
    bare = None if isinstance(stabilizer, Arbiter) else stabilizer
    r = run_episode(env, policy, seed, stabilizer=bare, arbiter=arbiter, safety=model,
                    gust=episode_kicks(scenario, seed),  # type: ignore[arg-type]
                    keep_states=starts)
    log = r.excursion_log
    judged = [e for e in log if e.ended != 'superseded']
    lost = endings(judged, r.outcome)
    extra: dict[str, Any] = {}
    if starts and r.states is not None:
        extra['starts'] = [(r.states[e.start], e.recovered) for e in judged]
    return {**extra, 'seed': seed, 'score': r.score, 'steps': r.steps, 'outcome': r.outcome,
            'nudges': r.nudges, 'kept': r.kept, 'stops': r.stops, 'kicks': r.gusts,
            'excursions': len(judged), 'back_inside': r.recovered,
            'superseded': len(log) - len(judged),
            'steps_outside': [e.steps for e in judged], 'excursion_log': log,
            **{f'lost_{k}': v for k, v in lost.items()}}


def endings(judged: Sequence[Any], outcome: str) -> dict[str, int]:
    """Count how the judged excursions not brought back inside ended.

    ``left``: the lander left L (the episode's |x| >= 1 end, or above y's bound); an
    excursion open at the episode's end is counted by the episode's outcome (``crash``,
    ``landed`` outside the band, ``timeout``). Superseded excursions are not judged.
    """
    out = dict.fromkeys(ENDINGS, 0)
    for e in judged:
        if e.ended == 'left':
            out['left'] += 1
        elif e.ended == 'episode_end':
            out[outcome if outcome in out else 'timeout'] += 1
    return out


def _boot_ratio_diff(num_a: FloatArray, den_a: FloatArray, num_b: FloatArray, den_b: FloatArray,
                     rng: np.random.Generator) -> tuple[float, float]:
    """95% paired bootstrap CI of sum(num_a)/sum(den_a) - sum(num_b)/sum(den_b)."""
    idx = rng.integers(0, len(num_a), (BOOTSTRAP, len(num_a)))
    with np.errstate(invalid='ignore', divide='ignore'):
        diff = (num_a[idx].sum(1) / den_a[idx].sum(1)) - (num_b[idx].sum(1) / den_b[idx].sum(1))
    diff = diff[np.isfinite(diff)]
    if not len(diff):
        return math.nan, math.nan
    return float(np.percentile(diff, 2.5)), float(np.percentile(diff, 97.5))


def summarize(rows: list[dict[str, Any]], base: list[dict[str, Any]],
              rng: np.random.Generator) -> dict[str, Any]:
    """Aggregate one cell's episodes and its paired differences to RL-only (same seeds)."""
    score = np.asarray([r['score'] for r in rows])
    b_score = np.asarray([r['score'] for r in base])
    crash = np.asarray([r['outcome'] == 'crash' for r in rows], dtype=np.float64)
    b_crash = np.asarray([r['outcome'] == 'crash' for r in base], dtype=np.float64)
    exc = np.asarray([r['excursions'] for r in rows], dtype=np.float64)
    back = np.asarray([r['back_inside'] for r in rows], dtype=np.float64)
    b_exc = np.asarray([r['excursions'] for r in base], dtype=np.float64)
    b_back = np.asarray([r['back_inside'] for r in base], dtype=np.float64)
    stats = summarize_excursions(e for r in rows for e in r['excursion_log']
                                 if e.ended != 'superseded')
    n = len(rows)
    s_lo, s_hi = bootstrap_ci(score - b_score, rng)
    c_lo, c_hi = bootstrap_ci(crash - b_crash, rng)
    i_lo, i_hi = _boot_ratio_diff(back, exc, b_back, b_exc, rng)
    return {
        'episodes': n, 'excursions': int(exc.sum()), 'back_inside': int(back.sum()),
        'back_inside_share': float(back.sum() / exc.sum()) if exc.sum() else math.nan,
        'back_inside_diff_ci_low': i_lo, 'back_inside_diff_ci_high': i_hi,
        'superseded': sum(r['superseded'] for r in rows),
        'mean_steps_outside': stats.mean_steps, 'p95_steps_outside': stats.p95_steps,
        'crash': float(crash.mean()), 'crash_diff_ci_low': c_lo, 'crash_diff_ci_high': c_hi,
        'landed': sum(r['outcome'] == 'landed' for r in rows) / n,
        'score': float(score.mean()), 'score_diff': float((score - b_score).mean()),
        'score_diff_ci_low': s_lo, 'score_diff_ci_high': s_hi,
        'nudges': sum(r['nudges'] for r in rows) / n,
        'kept': sum(r['kept'] for r in rows) / n,
        **{f'lost_{k}': sum(r[f'lost_{k}'] for r in rows) for k in ENDINGS},
    }


def evaluate(env_kind: str, scenarios: Sequence[str], policy_names: Sequence[str],
             strategies: Sequence[str], seeds: Sequence[int], cfg: EvalConfig, *,
             record_episodes: int, record_seed: int, progress: Any = None,
             episode_rows: list[dict[str, Any]] | None = None,
             model_store: bool = False, check_steps: int = 0) -> list[dict[str, Any]]:
    """Run every cell of one environment; return one summary row per cell.

    ``model_store``: plan on the transitions the shipped model carries (``selfstab train
    lander-transitions``) instead of recording a store per scenario; ``check_steps`` > 0:
    check every cell of a :data:`FROM_PARAMS` strategy from its own excursions
    (:func:`check_cell`, recoveries of at most that many steps).
    """
    env = make_env(env_kind)
    model = lander_model(env, env_kind, cfg.lam)
    policies = {name: load_policy(env, env_kind, name) for name in policy_names}
    rng = np.random.default_rng(record_seed)
    out: list[dict[str, Any]] = []
    for sc_name in scenarios:
        scenario = SCENARIOS[sc_name]
        store = None
        if model_store:
            store = model.transitions
            if not len(store):
                raise ConfigError(f'lander_{env_kind}_safety.npz carries no transitions; run '
                                  'selfstab train lander-transitions first')
        elif any(s.startswith('plan') for s in strategies):
            store = record_transitions(env, list(policies.values()), scenario,
                                       episodes=record_episodes, seed=record_seed)
        for pol_name, policy in policies.items():
            cells: dict[str, list[dict[str, Any]]] = {}
            for strategy in ('rl-only', *[s for s in strategies if s != 'rl-only']):
                stab = make_stabilizer(strategy, model, store, cfg)
                checked = check_steps > 0 and strategy in FROM_PARAMS
                rows = []
                for seed in seeds:
                    rows.append(play(env, policy, stab, scenario, seed, model, checked))
                    if progress is not None:
                        progress.update(1)
                cells[strategy] = rows
                decisions = decision_times(stab, len(seeds))
                if checked:
                    decisions.update(check_cell(model, cfg.lam, strategy, rows, check_steps))
                if episode_rows is not None:
                    episode_rows += [{'env': env_kind, 'scenario': sc_name, 'policy': pol_name,
                                      'strategy': strategy,
                                      **{k: v for k, v in r.items()
                                         if k not in ('excursion_log', 'starts')},
                                      'steps_outside': ' '.join(map(str, r['steps_outside']))}
                                     for r in rows]
                out.append({'env': env_kind, 'scenario': sc_name, 'policy': pol_name,
                            'strategy': strategy, 'transitions': len(store) if store else 0,
                            **summarize(rows, cells['rl-only'], rng), **decisions})
    return out


def check_cell(model: SafetyModel, lam: float, strategy: str, rows: list[dict[str, Any]],
               max_steps: int) -> dict[str, Any]:
    """What ``selfstab check`` predicts from a cell's own excursions, beside what happened.

    From the first state of every judged excursion of ``rows`` (played with ``starts``), the
    check runs the node's supervision of this strategy (:func:`lander_supervision`, the same
    rule) on the learned model the strategy believes, at most ``max_steps`` steps per start,
    without kicks. ``check_recovered``: the starts it predicts back in Z; ``check_unknown``:
    those it cannot tell (no data: counted as not recovered); ``check_agree``: starts where
    the prediction matches the episode; ``check_optimistic``: predicted back but not back.
    """
    from selfstab_ros.tools.check_continuous import check_supervision
    pairs = [p for r in rows for p in r.get('starts', ())]
    if not pairs:
        return {'check_starts': 0, 'check_back': 0, 'check_recovered': 0,
                'check_unknown': 0, 'check_agree': 0, 'check_optimistic': 0}
    starts = np.asarray([p[0] for p in pairs])
    back = np.asarray([p[1] for p in pairs], dtype=np.bool_)
    report = check_supervision(lander_supervision(model, lam, **FROM_PARAMS[strategy]),
                               starts=starts, samples=len(starts), max_steps=max_steps)
    said = np.asarray([o.recovered for o in report.outcomes], dtype=np.bool_)
    return {'check_starts': len(starts), 'check_back': int(back.sum()),
            'check_recovered': int(said.sum()),
            'check_unknown': sum(o.reason == 'unknown' for o in report.outcomes),
            'check_agree': int((said == back).sum()),
            'check_optimistic': int((said & ~back).sum())}


def decision_times(supervisor: Stabilizer | Arbiter | None, episodes: int) -> dict[str, Any]:
    """Return a shield's decision times (wall and CPU p50/p99, ms) and choices per episode.

    Empty for a supervisor whose strategy keeps no such record.
    """
    stabilizer = supervisor.stabilizer if isinstance(supervisor, Arbiter) else supervisor
    stats = getattr(getattr(stabilizer, 'strategy', None), 'stats', None)
    if stats is None or not stats.wall:
        return {}
    wall, cpu = np.asarray(stats.wall) * 1e3, np.asarray(stats.cpu) * 1e3
    return {'decision_p50_ms': float(np.percentile(wall, 50)),
            'decision_p99_ms': float(np.percentile(wall, 99)),
            'decision_cpu_p50_ms': float(np.percentile(cpu, 50)),
            'decision_cpu_p99_ms': float(np.percentile(cpu, 99)),
            'overrides_per_episode': stats.overrides / episodes,
            'kept_per_episode': stats.kept / episodes}


def goals(row: dict[str, Any], base: dict[str, Any]) -> tuple[bool, bool, bool]:
    """Return the issue's three goals for a cell, each met or not.

    At least 95% of excursions back inside (met when there was none); a crash rate not above
    RL-only's (point estimates); the paired 95% CI of the score difference not below 0.
    """
    share = row['back_inside_share']
    return (math.isnan(share) or share >= 0.95, row['crash'] <= base['crash'],
            row['score_diff_ci_low'] >= 0.0)


def _f(x: float, digits: int = 1, pct: bool = False) -> str:
    if isinstance(x, float) and math.isnan(x):
        return 'n/a'
    return f'{100 * x:.{digits}f}%' if pct else f'{x:.{digits}f}'


def markdown(rows: list[dict[str, Any]]) -> str:
    """Return the results table (one line per cell)."""
    lines = ['| env | scenario | policy | strategy | back inside | mean / p95 steps outside '
             '| crash | landed | score | score vs RL-only (95% CI) | goals | decision p50 / p99 '
             '(CPU p99) ms |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    base = {(r['env'], r['scenario'], r['policy']): r for r in rows if r['strategy'] == 'rl-only'}
    for r in rows:
        b = base[(r['env'], r['scenario'], r['policy'])]
        met = '' if r['strategy'] == 'rl-only' else ''.join(
            'Y' if g else 'n' for g in goals(r, b))
        diff = '' if r['strategy'] == 'rl-only' else (
            f'{r["score_diff"]:+.1f} ({r["score_diff_ci_low"]:+.1f}..'
            f'{r["score_diff_ci_high"]:+.1f})')
        lines.append(
            f'| {r["env"]} | {r["scenario"]} | {r["policy"]} | {r["strategy"]} | '
            f'{r["back_inside"]}/{r["excursions"]} ({_f(r["back_inside_share"], 0, True)}) | '
            f'{_f(r["mean_steps_outside"])} / {_f(r["p95_steps_outside"], 0)} | '
            f'{_f(r["crash"], 1, True)} | {_f(r["landed"], 0, True)} | {r["score"]:.1f} | '
            f'{diff} | {met} | {_decision(r)} |')
    lines.append('')
    lines.append('goals (Y/n): >= 95% of excursions back inside; crash rate not above '
                 "RL-only's; the paired 95% CI of the score difference not below 0.")
    lines += ['', summary_markdown(rows), '', endings_markdown(rows)]
    if any('check_starts' in r for r in rows):
        lines += ['', check_markdown(rows)]
    return '\n'.join(lines)


def check_markdown(rows: list[dict[str, Any]]) -> str:
    """Return the table of the check's predictions from each cell's own excursions."""
    lines = ["``selfstab check`` from each judged excursion's first state (the node's rule on "
             'the model it plans on, no kicks) beside the episodes:', '',
             '| env | scenario | policy | strategy | excursions | back inside | check predicts '
             '| of which unknown | agree | predicted back, not back |',
             '|---|---|---|---|---|---|---|---|---|---|']
    total = dict.fromkeys(('n', 'back', 'said', 'unknown', 'agree', 'opt'), 0)
    for r in rows:
        if 'check_starts' not in r:
            continue
        n = int(r['check_starts'])
        back = int(r['check_back'])
        parts = (n, back, int(r['check_recovered']), int(r['check_unknown']),
                 int(r['check_agree']), int(r['check_optimistic']))
        for key, v in zip(total, parts):
            total[key] += v
        lines.append(f'| {r["env"]} | {r["scenario"]} | {r["policy"]} | {r["strategy"]} | '
                     f'{n} | {_part(back, n)} | {_part(parts[2], n)} | {parts[3]} | '
                     f'{_part(parts[4], n)} | {parts[5]} |')
    n = total['n']
    lines.append(f'| all | | | | {n} | {_part(total["back"], n)} | {_part(total["said"], n)} '
                 f'| {total["unknown"]} | {_part(total["agree"], n)} | {total["opt"]} |')
    return '\n'.join(lines)


#: The policies a supervisor must not spoil (the rest are weak: the early DQN).
STRONG = ('dqn', 'heuristic')


def summary_markdown(rows: list[dict[str, Any]]) -> str:
    """Return one line per strategy over the cells of ``rows`` (score differences to RL-only).

    Mean score difference over all cells, the strong policies' (:data:`STRONG`) and the weak
    ones'; cells whose paired CI lies above / below 0; cells whose crash rate is not above
    RL-only's; cells with more excursions back inside than RL-only; cells with >= 95% back.
    """
    base = {(r['env'], r['scenario'], r['policy']): r for r in rows if r['strategy'] == 'rl-only'}
    lines = ['Over the cells (score difference to RL-only):', '',
             '| strategy | cells | mean score vs RL-only | strong policies | weak policy | '
             "significantly better / worse | crash rate not above RL-only's | more back "
             'inside than RL-only | >= 95% back inside |',
             '|---|---|---|---|---|---|---|---|---|']

    def mean(values: list[float]) -> str:
        return f'{np.mean(values):+.1f}' if values else 'n/a'
    for strat in ALL_STRATEGIES[1:]:
        sel = [r for r in rows if r['strategy'] == strat]
        if not sel:
            continue
        b = [base[(r['env'], r['scenario'], r['policy'])] for r in sel]
        strong = [r['score_diff'] for r in sel if _strong(r['policy'])]
        weak = [r['score_diff'] for r in sel if not _strong(r['policy'])]
        better = sum(r['score_diff_ci_low'] > 0 for r in sel)
        worse = sum(r['score_diff_ci_high'] < 0 for r in sel)
        calm = sum(r['crash'] <= o['crash'] for r, o in zip(sel, b))
        more = sum(r['back_inside_share'] > o['back_inside_share'] for r, o in zip(sel, b))
        high = sum(r['back_inside_share'] >= 0.95 for r in sel)
        lines.append(f'| {strat} | {len(sel)} | {mean([r["score_diff"] for r in sel])} | '
                     f'{mean(strong)} | {mean(weak)} | {better} / {worse} | {calm} | {more} | '
                     f'{high} |')
    return '\n'.join(lines)


def _strong(policy: str) -> bool:
    """Whether a cell's policy is one of :data:`STRONG` (``heuristic/shipped``: the twin's)."""
    return policy.split('/')[0] in STRONG


def _decision(row: dict[str, Any]) -> str:
    """A cell's decision times (wall p50 / p99 and CPU p99, ms); empty when not recorded."""
    try:
        wall50, wall99, cpu99 = (float(row[k]) for k in (
            'decision_p50_ms', 'decision_p99_ms', 'decision_cpu_p99_ms'))
    except (KeyError, TypeError, ValueError):
        return ''
    return f'{wall50:.1f} / {wall99:.1f} ({cpu99:.1f})'


def _part(n: int, total: int) -> str:
    return f'{n} ({_f(n / total if total else math.nan, 0, True)})'


def endings_markdown(rows: list[dict[str, Any]]) -> str:
    """Return the table of how the excursions not brought back inside ended, per strategy.

    Summed over the cells of ``rows``; each ending as a count and its share of the judged
    excursions (``1 - share`` of an ending bounds the share back inside while that ending
    is left as it is).
    """
    lines = ['How the judged excursions not brought back inside ended (all cells; those a '
             'kick superseded are not judged):', '',
             '| strategy | judged | back inside | left L | crash | landed outside | timeout | '
             'superseded |',
             '|---|---|---|---|---|---|---|---|']
    for strat in ALL_STRATEGIES:
        sel = [r for r in rows if r['strategy'] == strat]
        if not sel:
            continue
        judged = sum(r['excursions'] for r in sel)
        lost = [sum(r[f'lost_{k}'] for r in sel) for k in ENDINGS]
        back = sum(r['back_inside'] for r in sel)
        lines.append(f'| {strat} | {judged} | {_part(back, judged)} | '
                     + ' | '.join(_part(n, judged) for n in lost)
                     + f' | {sum(r["superseded"] for r in sel)} |')
    return '\n'.join(lines)


def plot(path: Path, rows: list[dict[str, Any]]) -> None:
    """Two panels per cell group: share back inside, and the score difference with its CI."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    groups = sorted({(r['env'], r['scenario'], r['policy']) for r in rows})
    strategies = [s for s in ALL_STRATEGIES if any(r['strategy'] == s for r in rows)]
    colors = dict(zip(ALL_STRATEGIES, ('grey', 'tab:orange', 'tab:blue', 'tab:green',
                                       'tab:purple', 'tab:brown', 'tab:red', 'tab:olive',
                                       'tab:pink', 'tab:cyan', 'gold')))
    fig, axes = plt.subplots(2, 1, figsize=(max(6.0, 0.9 * len(groups) + 2), 6.4), dpi=80)
    width = 0.8 / len(strategies)
    x = np.arange(len(groups))
    for j, strat in enumerate(strategies):
        share, diff, lo, hi = [], [], [], []
        for g in groups:
            r = next(r for r in rows if (r['env'], r['scenario'], r['policy']) == g
                     and r['strategy'] == strat)
            share.append(r['back_inside_share'])
            diff.append(r['score_diff'])
            lo.append(r['score_diff'] - r['score_diff_ci_low'] if strat != 'rl-only' else 0.0)
            hi.append(r['score_diff_ci_high'] - r['score_diff'] if strat != 'rl-only' else 0.0)
        pos = x + (j - (len(strategies) - 1) / 2) * width
        axes[0].bar(pos, share, width, color=colors[strat], label=strat)
        axes[1].bar(pos, diff, width, yerr=[lo, hi], color=colors[strat], capsize=2,
                    label=strat)
    axes[0].axhline(0.95, color='tab:red', ls='--', lw=0.8, label='goal 95%')
    axes[0].set_ylabel('excursions back inside')
    axes[0].set_ylim(0, 1.05)
    axes[1].axhline(0, color='black', lw=0.8)
    axes[1].set_ylabel('score - RL-only (paired 95% CI)')
    labels = [f'{e}\n{s}\n{p}' for e, s, p in groups]
    for ax in axes:
        ax.set_xticks(x, labels, fontsize=7)
    axes[0].legend(fontsize=7, ncol=5, loc='lower right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write dict rows; the header holds every row's keys, in order of first appearance."""
    if not rows:
        return
    names = list(dict.fromkeys(k for row in rows for k in row))
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        writer = csv.DictWriter(fh, fieldnames=names, restval='')
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f'{v:.4f}' if isinstance(v, float) else v)
                             for k, v in row.items()})


@dataclass(frozen=True)
class Options:
    """One evaluation: what is played, how often, and with which settings.

    Envs, scenarios, policies and supervised strategies (RL-only always runs); episodes per
    cell from ``seed``; Z's lambda and the nudge periods; plan's settings (None keeps
    ``EvalConfig``'s; ``plan_progress`` sets the planner's ``nominal_progress`` for
    every plan strategy with a margin, ``plan_safety`` adds safety terms to
    ``LANDER_PLANNER``'s); the recorded episodes (or the shipped model's store); the output
    folder; ``fault``: a :class:`~selfstab_ros.experiments.lander_fault.FaultScenario` to play
    every episode under (None: no fault).
    """

    envs: tuple[str, ...] = ENV_KINDS
    scenarios: tuple[str, ...] = ('shoves', 'gusts')
    policies: tuple[str, ...] = POLICIES
    strategies: tuple[str, ...] = STRATEGIES[1:]
    episodes: int = 100
    seed: int = 30000
    lam: float = 0.2
    nu_baseline: int = 10
    nu_plan: int | None = None
    plan_horizon: int | None = None
    plan_margin: float | None = None
    plan_refit: int | None = None
    plan_progress: bool = False
    plan_safety: tuple[SafetyTerm, ...] = ()
    model_store: bool = False
    record_episodes: int = 200
    out: Path = Path('out/lander_eval')
    progress: bool = True
    fault: Any = None
    check_steps: int = 0


@dataclass(frozen=True)
class Setup:
    """What one run plays, from its :class:`Options`: the seeds, the strategies, the settings."""

    seeds: list[int]
    strategies: list[str]
    cfg: EvalConfig
    progress: Any


def setup(options: Options) -> Setup:
    """Check the options and derive the run's seeds, strategies, settings and progress bar.

    Raises ``ConfigError`` for an unknown env, scenario, policy or strategy.
    """
    from selfstab_ros.extras import tqdm

    envs, scenarios, policies = options.envs, options.scenarios, options.policies
    strategies = ['rl-only'] + [s for s in options.strategies if s != 'rl-only']
    for name, given, allowed in (('env', envs, ENV_KINDS), ('scenario', scenarios, SCENARIOS),
                                 ('policy', policies, POLICIES),
                                 ('strategy', strategies, ALL_STRATEGIES)):
        for g in given:
            if g not in allowed:
                raise ConfigError(f'unknown {name} {g!r}; choose from {list(allowed)}')
    episodes = options.episodes
    seeds = [options.seed + i for i in range(episodes)]
    cfg = EvalConfig(lam=options.lam, nu_baseline=options.nu_baseline)
    if options.plan_margin is not None:
        cfg = dataclasses.replace(cfg, plan_margin=options.plan_margin)
    if options.plan_refit is not None:
        cfg = dataclasses.replace(cfg, planner=dataclasses.replace(
            cfg.planner, refit_depth=options.plan_refit))
    if options.plan_progress or options.plan_safety:
        cfg = dataclasses.replace(cfg, planner=dataclasses.replace(
            cfg.planner, nominal_progress=options.plan_progress,
            safety_terms=(*cfg.planner.safety_terms, *options.plan_safety)))
    if options.nu_plan is not None or options.plan_horizon is not None:
        nu = options.nu_plan or cfg.nu_plan
        cfg = dataclasses.replace(cfg, nu_plan=nu, planner=dataclasses.replace(
            cfg.planner, hold=nu, horizon=options.plan_horizon or cfg.planner.horizon))
    total = len(envs) * len(scenarios) * len(policies) * len(strategies) * episodes
    progress = tqdm(total=total, disable=not options.progress, unit='ep', mininterval=10.0,
                    desc='lander-eval', file=sys.stderr)
    return Setup(seeds, strategies, cfg, progress)


def run(options: Options) -> str:
    """Evaluate every cell, write the CSVs, figure, table and config to ``out``; return the text.

    Raises ``ConfigError`` for an unknown env, scenario, policy or strategy or for a fault
    (played by :func:`selfstab_ros.experiments.lander_fault.run`), ``OSError`` for unwritable
    output.
    """
    if options.fault is not None:
        raise ConfigError('a fault scenario is played by lander_fault.run')
    t0 = time.perf_counter()
    run_setup = setup(options)
    seeds, strategies, cfg, progress = (run_setup.seeds, run_setup.strategies, run_setup.cfg,
                                        run_setup.progress)
    envs, scenarios, policies = options.envs, options.scenarios, options.policies
    episodes, record = options.episodes, options.record_episodes
    rows: list[dict[str, Any]] = []
    episode_rows: list[dict[str, Any]] = []
    for env_kind in envs:
        rows += evaluate(env_kind, scenarios, policies, strategies, seeds, cfg,
                         record_episodes=record, record_seed=options.seed + 500_000,
                         progress=progress, episode_rows=episode_rows,
                         model_store=options.model_store, check_steps=options.check_steps)
    progress.close()
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / 'lander_eval.csv', rows)
    write_csv(out / 'lander_eval_episodes.csv', episode_rows)
    plot(out / 'lander_eval.png', rows)
    seconds = time.perf_counter() - t0
    text = (f'# Lander evaluation: lambda {cfg.lam}, {episodes} episodes per cell (seeds '
            f'{seeds[0]}..{seeds[-1]}), {record} recorded episodes for plan; nu '
            f'{cfg.nu_baseline} (greedy, lookahead), {cfg.nu_plan} (plan, horizon '
            f'{cfg.planner.horizon})\n\n'
            f'{markdown(rows)}\n\nrun time {seconds:.0f} s\n')
    (out / 'lander_eval.md').write_text(text, encoding='utf-8')
    (out / 'lander_eval_config.json').write_text(json.dumps(
        {'lam': cfg.lam, 'nu_baseline': cfg.nu_baseline, 'nu_plan': cfg.nu_plan,
         'hysteresis_baseline': cfg.hysteresis_baseline,
         'hysteresis_plan': cfg.hysteresis_plan, 'planner': asdict(cfg.planner),
         'plan_margin': cfg.plan_margin,
         'scenarios': {k: asdict(v) for k, v in SCENARIOS.items()}, 'episodes': episodes,
         'first_seed': options.seed, 'record_episodes': record}, indent=2, default=str) + '\n',
        encoding='utf-8')
    return text
