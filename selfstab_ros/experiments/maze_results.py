"""The results of the maze experiment: per perturbation, per episode, per scenario and layout.

Plain records that :mod:`selfstab_ros.experiments.maze` fills and
:mod:`selfstab_ros.experiments.maze_report` turns into tables, CSV files and figures.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: scenario key -> label; the order of the tables and figures.
SCENARIOS = {
    'no_perturbations': 'no perturbations',
    'rl_only': 'RL only',
    'rl_ss_greedy': 'RL + SS greedy (paper)',
    'rl_ss_field': 'RL + SS field (ours)',
}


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
