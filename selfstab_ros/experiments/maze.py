"""``selfstab experiment maze``: the paper's Maze deployment (Table 3, Fig. 1), open and walled.

Four scenarios per layout, every one driven by the trained Q-table (``config/models``):
no perturbations; RL only (a random move where the Q-table has no row, as the paper); RL + SS
with the paper's greedy Algorithm 1; RL + SS with the ``field`` strategy (BFS distance-to-safety
field with blocked edges learned online). Loops call the pure dynamics of
``selfstab_ros.worlds.maze`` directly (no gymnasium wrapper) and the core ``Stabilizer`` once per
step. Writes ``episodes.csv``, ``perturbations.csv``, ``results.md``, ``summary.json`` and the
PNG figures (``maze_report``).
"""
from __future__ import annotations

import copy
import json
import math
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.core.visited import VisitedStates
from selfstab_ros.experiments.maze_report import report, write_csv, write_figures
from selfstab_ros.experiments.maze_results import (
    SCENARIOS,
    EpisodeRecord,
    PerturbationRecord,
    ScenarioResult,
)
from selfstab_ros.learning.qlearning import QTable
from selfstab_ros.learning.train_maze import artifact_paths, default_out
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Kind
from selfstab_ros.worlds.maze import (
    OUTCOME_ILLEGITIMATE,
    STAY,
    MazeLayout,
    MazeParams,
    bfs_distances,
    load_layout,
    start_state,
    step,
)

QUICK_EPISODES = 300


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run.

    Attributes:
        episodes: episodes per scenario and layout.
        seed: episode i uses start and perturbation streams seeded by (seed, i), the same in
            every scenario and layout (common random numbers).
        layouts: layout names or paths.
        params: the episode rules and perturbation model.
        models: directory of the trained ``maze_<layout>_{qtable,model}.npz`` files.
        block_after: the field strategy's no-change outcomes before an edge counts as blocked.

    """

    episodes: int = 5000
    seed: int = 0
    layouts: tuple[str, ...] = ('open', 'walls')
    params: MazeParams = MazeParams()
    models: Path = field(default_factory=default_out)
    block_after: int = StabilizerConfig.block_after


def _episode_seeds(seed: int, episode: int) -> tuple[int, int]:
    state = np.random.SeedSequence([seed, episode]).generate_state(2)
    return int(state[0]), int(state[1])


def supervisor(stabilizer: Stabilizer) -> Arbiter:
    """The node's rule in lock step: the grid's stop and hold command is to stay in place."""
    arbiter = Arbiter(ArbiterConfig(trigger='paired'), stabilizer)
    arbiter.set_active(True, 'active')
    return arbiter


def _act(arbiter: Arbiter | None, policy: Any, cell: tuple[int, int],
         agent_rng: random.Random) -> int:
    """One control step: the Q-policy, overridden by the arbiter; random without a Q-row."""
    nominal = policy(cell)
    if arbiter is not None:
        command = arbiter.step(cell, nominal)
        if command.kind is not Kind.NOMINAL:
            return STAY if command.action is None else command.action
    return int(agent_rng.random() * 4) if nominal is None else nominal


def self_stabilize(layout: MazeLayout, params: MazeParams,
                   arbiter: Arbiter | Stabilizer | None,
                   policy: Any, cell: tuple[int, int], t: int,
                   agent_rng: random.Random) -> tuple[str, int | None]:
    """Continue a copy of the robot from an unsafe ``cell`` at step ``t`` with no further push.

    The paper's self-stabilization "provided there are no further perturbations", measured
    counterfactually: copies of the arbiter (a Stabilizer is wrapped in one), with what it
    has learned so far, and of the random stream run until Z holds, the robot leaves the grid
    or the step limit is reached.
    Returns the outcome (``recovered``, ``left_grid``, ``timeout``) and the recovery time.
    """
    calm = MazeParams(**{**asdict(params), 'perturb_prob': 0.0})
    copy_ = None
    if isinstance(arbiter, Stabilizer):
        arbiter = supervisor(arbiter)
    if arbiter is not None and arbiter.stabilizer is not None:
        stabilizer = arbiter.stabilizer
        shared = [stabilizer.model, *(v for v in vars(stabilizer).values()
                                      if isinstance(v, (SafetyModel, VisitedStates)))]
        copy_ = copy.deepcopy(arbiter, {id(v): v for v in shared})
    rng = random.Random()
    rng.setstate(agent_rng.getstate())
    start = t
    while t < params.step_limit:
        res = step(layout, calm, cell, _act(copy_, policy, cell, rng), t, rng)
        t += 1
        if res.outcome == OUTCOME_ILLEGITIMATE:
            return 'left_grid', None
        cell = res.state
        if layout.is_safe(cell):
            return 'recovered', t - start
    return 'timeout', None


def _resolve(pending: list[PerturbationRecord], outcome: str, t: int) -> None:
    for rec in pending:
        rec.outcome, rec.resolved_step = outcome, t
        if outcome in ('recovered', 'pushed_back'):
            rec.recovery_time = t - rec.step


def run_scenario(layout: MazeLayout, qtable: QTable, model: SafetyModel, scenario: str,
                 config: ExperimentConfig) -> ScenarioResult:
    """Run one scenario for ``config.episodes`` episodes on a layout."""
    if scenario not in SCENARIOS:
        raise SelfStabError(f'unknown scenario {scenario!r}; choose from {list(SCENARIOS)}')
    params = config.params
    if scenario == 'no_perturbations':
        params = MazeParams(**{**asdict(params), 'perturb_prob': 0.0})
    stabilizer = arbiter = None
    if scenario.startswith('rl_ss_'):
        strategy = scenario[len('rl_ss_'):]
        stabilizer = Stabilizer(model, StabilizerConfig(
            strategy=strategy, block_after=config.block_after if strategy == 'field' else 1))
        arbiter = supervisor(stabilizer)
    bfs = bfs_distances(layout)
    result = ScenarioResult(layout.name, scenario)
    began = time.perf_counter()
    is_safe, in_grid, policy = layout.is_safe, layout.in_grid, qtable.action
    for episode in range(config.episodes):
        env_seed, agent_seed = _episode_seeds(config.seed, episode)
        env_rng, agent_rng = random.Random(env_seed), random.Random(agent_seed)
        cell = start_state(layout, env_rng)
        if arbiter is not None:
            arbiter.reset()
        pending: list[PerturbationRecord] = []
        score, pushes, ring, recovered = 0.0, 0, 0, 0
        t = 0
        while True:
            action = _act(arbiter, policy, cell, agent_rng)
            res = step(layout, params, cell, action, t, env_rng)
            t += 1
            score += res.reward
            if pending and in_grid(res.moved_to) and is_safe(res.moved_to):
                _resolve(pending, 'recovered', t)
                recovered += len(pending)
                pending = []
            push = res.perturbation
            if push is not None:
                pushes += 1
                for old in pending:
                    old.interrupted = True
                in_ring = push.legitimate and push.extent > 0
                rec = PerturbationRecord(
                    layout.name, scenario, episode, t, push.before, push.after, push.extent,
                    push.legitimate, in_ring, is_safe(push.before),
                    float(bfs[push.after]) if push.legitimate else math.inf,
                    params.step_limit - t)
                result.perturbations.append(rec)
                if in_ring:
                    ring += 1
                    pending.append(rec)
                    rec.self_stabilized, rec.stabilization_time = self_stabilize(
                        layout, params, arbiter, policy, push.after, t, agent_rng)
            cell = res.state
            if pending and push is not None and in_grid(cell) and is_safe(cell):
                # Pushed back into Z: Z holds again (the paper's criterion), by luck.
                _resolve(pending, 'pushed_back', t)
                recovered += len(pending)
                pending = []
            if res.terminated or res.truncated:
                outcome = res.outcome or ''
                if outcome == OUTCOME_ILLEGITIMATE:
                    why = 'pushed_off' if push is not None and not push.legitimate else 'left_grid'
                else:
                    why = outcome
                _resolve(pending, why, t)
                break
        result.episodes.append(EpisodeRecord(layout.name, scenario, episode, score, t,
                                             res.outcome or '', pushes, ring, recovered))
    result.seconds = time.perf_counter() - began
    strategy = getattr(stabilizer, 'strategy', None)
    result.blocked_edges_learned = int(getattr(strategy, 'blocked_edges', 0))
    return result


def load_artifacts(models: Path, layout: str) -> tuple[QTable, SafetyModel]:
    """Load the trained Q-table and SafetyModel of a layout."""
    q_path, m_path = artifact_paths(models, layout)
    return QTable.load(q_path), SafetyModel.load(m_path)


def run(config: ExperimentConfig) -> list[ScenarioResult]:
    """Run every scenario on every layout."""
    results = []
    for name in config.layouts:
        layout = load_layout(name)
        qtable, model = load_artifacts(config.models, layout.name)
        for scenario in SCENARIOS:
            results.append(run_scenario(layout, qtable, model, scenario, config))
    return results


@dataclass(frozen=True)
class MazeRun:
    """What :func:`run_experiment` did: the results, the report text, the simulation time."""

    results: list[ScenarioResult]
    text: str
    seconds: float


def run_experiment(config: ExperimentConfig, out: Path, *, figures: bool = True) -> MazeRun:
    """Run every scenario and write episodes/perturbations CSV, results.md, summary.json, PNGs."""
    began = time.perf_counter()
    results = run(config)
    seconds = time.perf_counter() - began
    out.mkdir(parents=True, exist_ok=True)
    write_csv(results, out)
    text = report(results, episodes=config.episodes, seed=config.seed, params=config.params,
                  seconds=seconds)
    (out / 'results.md').write_text(text + '\n', encoding='utf-8')
    summary = {f'{r.layout}/{r.scenario}': r.stats() for r in results}
    (out / 'summary.json').write_text(json.dumps(summary, indent=1) + '\n', encoding='utf-8')
    if figures:
        write_figures(results, out)
    return MazeRun(results, text, seconds)
