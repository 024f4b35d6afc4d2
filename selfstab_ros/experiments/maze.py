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

import argparse
import copy
import json
import math
import random
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.core.visited import VisitedStates
from selfstab_ros.experiments.maze_report import (
    SCENARIOS,
    report,
    write_csv,
    write_figures,
)
from selfstab_ros.learning.qlearning import QTable
from selfstab_ros.learning.train_maze import DEFAULT_OUT as MODELS_DIR
from selfstab_ros.learning.train_maze import artifact_paths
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


@dataclass
class PerturbationRecord:
    """One perturbation and what became of it."""

    layout: str
    scenario: str
    episode: int
    step: int
    before: tuple[int, int]
    after: tuple[int, int]
    extent: int
    legitimate: bool
    in_ring: bool
    from_safe: bool
    bfs_optimum: float
    steps_left: int
    outcome: str = ''
    recovery_time: int | None = None
    resolved_step: int | None = None
    interrupted: bool = False
    self_stabilized: str = ''
    stabilization_time: int | None = None

    @property
    def recovered(self) -> bool:
        """Z held again before the episode ended (the paper's criterion), by a move or a push."""
        return self.outcome in ('recovered', 'pushed_back')

    @property
    def recoverable(self) -> bool:
        """A ring perturbation with a wall-respecting path back to Z within the steps left."""
        return (self.in_ring and math.isfinite(self.bfs_optimum)
                and self.steps_left >= self.bfs_optimum)


@dataclass(frozen=True)
class EpisodeRecord:
    """One deployment episode."""

    layout: str
    scenario: str
    episode: int
    score: float
    steps: int
    outcome: str
    perturbations: int
    ring_perturbations: int
    recovered: int


@dataclass
class ScenarioResult:
    """Episodes and perturbations of one scenario on one layout."""

    layout: str
    scenario: str
    episodes: list[EpisodeRecord] = field(default_factory=list)
    perturbations: list[PerturbationRecord] = field(default_factory=list)
    seconds: float = 0.0
    blocked_edges_learned: int = 0

    def stats(self) -> dict[str, Any]:
        """Return the aggregate statistics of Table 3 and the recovery figures."""
        scores = np.asarray([e.score for e in self.episodes], dtype=np.float64)
        ring = [p for p in self.perturbations if p.in_ring]
        recovered = [p for p in ring if p.recovered]
        recoverable = [p for p in ring if p.recoverable]
        stabilized = [p for p in ring if p.self_stabilized == 'recovered']
        # Recovery time against extent: pushes from Z (a fresh recovery), as in the paper,
        # where no push comes during the stabilization loop; a push during a recovery keeps
        # the target eta chosen when it began (Algorithm 1), so its time may exceed d_Z.
        fresh = [p for p in stabilized if p.from_safe]
        out: dict[str, Any] = {
            'episodes': len(scores), 'max': float(scores.max()), 'min': float(scores.min()),
            'mean': float(scores.mean()), 'std': float(scores.std()),
            'perturbations': len(self.perturbations), 'ring_perturbations': len(ring),
            'off_grid_perturbations': sum(not p.legitimate for p in self.perturbations),
            'recovered': len(recovered), 'recoverable': len(recoverable),
            'pushed_back': sum(p.outcome == 'pushed_back' for p in ring),
            'self_stabilized': len(stabilized),
            'self_stabilized_of_recoverable': sum(
                p.self_stabilized == 'recovered' for p in recoverable),
            'outcomes': {k: sum(e.outcome == k for e in self.episodes)
                         for k in ('goal', 'illegitimate', 'timeout')},
            'seconds': self.seconds, 'blocked_edges_learned': self.blocked_edges_learned,
        }
        out['recovery_pct'] = 100.0 * len(recovered) / len(ring) if ring else None
        out['self_stabilized_pct'] = 100.0 * len(stabilized) / len(ring) if ring else None
        out['self_stabilized_of_recoverable_pct'] = (
            100.0 * out['self_stabilized_of_recoverable'] / len(recoverable)
            if recoverable else None)
        out['fresh_self_stabilized'] = len(fresh)
        if fresh:
            times = np.asarray([p.stabilization_time for p in fresh], dtype=np.float64)
            extents = np.asarray([p.extent for p in fresh], dtype=np.float64)
            optimum = np.asarray([p.bfs_optimum for p in fresh], dtype=np.float64)
            out['mean_recovery_time'] = float(times.mean())
            out['mean_extent'] = float(extents.mean())
            out['mean_bfs_optimum'] = float(optimum.mean())
            out['time_equals_extent_pct'] = 100.0 * float(np.mean(times == extents))
            out['time_equals_optimum_pct'] = 100.0 * float(np.mean(times == optimum))
            out['slope'] = (float(np.polyfit(extents, times, 1)[0])
                            if len(set(extents.tolist())) > 1 else None)
        return out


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
    models: Path = MODELS_DIR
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment from the command line; return the exit code."""
    parser = argparse.ArgumentParser(prog='selfstab experiment maze', description=__doc__)
    parser.add_argument('--episodes', type=int, default=None,
                        help=f'episodes per scenario (default 5000; {QUICK_EPISODES} with '
                        '--quick)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--layout', default='both', help='open, walls or both (default both)')
    parser.add_argument('--out', default='out/maze', help='output directory (default out/maze)')
    parser.add_argument('--models', default=str(MODELS_DIR),
                        help='directory of the trained artifacts (default config/models)')
    parser.add_argument('--quick', action='store_true',
                        help=f'{QUICK_EPISODES} episodes unless --episodes says otherwise')
    parser.add_argument('--block-after', type=int, default=StabilizerConfig.block_after,
                        help='field strategy: no-change nudges before an edge is blocked '
                             '(default: the core default, %(default)s)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    episodes = args.episodes if args.episodes is not None else (
        QUICK_EPISODES if args.quick else 5000)
    if episodes < 1:
        parser.error('--episodes must be >= 1')
    layouts = ('open', 'walls') if args.layout == 'both' else (args.layout,)
    config = ExperimentConfig(episodes=episodes, seed=args.seed, layouts=layouts,
                              models=Path(args.models), block_after=args.block_after)
    out = Path(args.out)
    try:
        began = time.perf_counter()
        results = run(config)
        seconds = time.perf_counter() - began
        out.mkdir(parents=True, exist_ok=True)
        write_csv(results, out)
        text = report(results, config, seconds)
        (out / 'results.md').write_text(text + '\n', encoding='utf-8')
        summary = {f'{r.layout}/{r.scenario}': r.stats() for r in results}
        (out / 'summary.json').write_text(json.dumps(summary, indent=1) + '\n',
                                          encoding='utf-8')
        if not args.no_figures:
            write_figures(results, out)
    except SelfStabError as exc:
        print(f'selfstab experiment maze: {exc}', file=sys.stderr)
        return 2
    print(text)
    print(f'\nsimulation {seconds:.1f} s; wrote {out}/episodes.csv, perturbations.csv, '
          f'results.md, summary.json{"" if args.no_figures else ", maze_*.png"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
