"""The bridge's logic without ROS: episodes, perturbations, recoveries and their reports.

A ``Session`` drives one world: ``start()`` returns the first state; every ``command(cmd)``
answers the last published state and returns the next ``Tick`` (the state to publish and any
perturbation or episode report). Episode ends are two-phase, so every published state gets
exactly one command (the lock-step contract of docs/interfaces.md): the terminal state (goal,
off the grid, crash, landed, timeout) is published, the command it receives is recorded as the
episode's ``final_cmd`` (the stop command when a supervisor sits in between), then the next
episode starts.

Recoveries are counted from the states alone, with the same predicates as the supervisor, by
the one excursion definition (``selfstab_ros.core.excursions``): an *excursion* starts when a
legitimate state fails Z (after a perturbation, or by the robot's own moves) and ends when Z
holds again; its extent is d_Z at its first state, its recovery time the number of steps until Z
holds. A perturbation during an excursion supersedes it (a new one starts if the push lands
outside Z); leaving L or the episode's end closes it unrecovered.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.excursions import ExcursionTracker
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.regions import Box
from sim_bridge.worlds.base import FloatArray, Perturbation, World


@dataclass(frozen=True)
class SafetyRegions:
    """The legitimate and safe regions and the metric the bridge reports extents in."""

    legitimate: Box
    safe: Box
    metric: Metric

    def is_legitimate(self, state: FloatArray) -> bool:
        """L(state)."""
        return self.legitimate.contains(state)

    def is_legitimate_and_safe(self, state: FloatArray) -> bool:
        """L(state) and Z(state): in the legitimate and in the safe region."""
        return self.legitimate.contains(state) and self.safe.contains(state)

    def distance_to_safety(self, state: FloatArray) -> float:
        """d_Z(state) to the safe box under the metric."""
        return self.safe.distance(state, self.metric)

    def tracker(self) -> ExcursionTracker:
        """Return an excursion tracker for these regions (Z, L and d_Z for the extents)."""
        return ExcursionTracker(self.safe.contains, self.legitimate.contains,
                                self.distance_to_safety)


def grid_regions(rows: int, cols: int, safe_low: tuple[int, int],
                 safe_high: tuple[int, int]) -> SafetyRegions:
    """Regions of a maze: the grid, the safe square, Manhattan distance."""
    return SafetyRegions(Box.from_bounds((1, 1), (rows, cols)),
                         Box.from_bounds(safe_low, safe_high), Metric.named('manhattan'))


def lander_regions(safe_x: float) -> SafetyRegions:
    """Regions of the lander: |x| < 1 (on screen), the paper's constraint |x| <= lambda."""
    if not 0.0 < safe_x < 1.0:
        raise ConfigError(f'safe_x (lambda) must be in (0, 1), got {safe_x}')
    inf = math.inf
    return SafetyRegions(
        Box.from_bounds((-1.0,) + (-inf,) * 7, (1.0,) + (inf,) * 7),
        Box.from_bounds((-safe_x,) + (-inf,) * 7, (safe_x,) + (inf,) * 7),
        Metric.named('manhattan'))


@dataclass(frozen=True)
class SessionParams:
    """Episode and perturbation settings.

    Attributes:
        perturb_prob: p, the probability of a random perturbation after each step.
        max_steps: steps after which an episode ends with outcome ``timeout``.
        seed: seeds the episodes (start states, physics noise) and the perturbations.

    """

    perturb_prob: float = 0.0
    max_steps: int = 200
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.perturb_prob <= 1.0:
            raise ConfigError(f'perturb_prob must be in [0, 1], got {self.perturb_prob}')
        if self.max_steps < 1:
            raise ConfigError(f'max_steps must be >= 1, got {self.max_steps}')


@dataclass
class Tick:
    """What the bridge publishes after a command (or at the start).

    Attributes:
        state: the state to publish.
        episode: the episode it belongs to (0-based).
        step: its step index in the episode.
        perturbation: the perturbation report produced with this state, or None.
        episode_result: the report of the episode that just ended, or None.
        terminal: this state ends its episode (the next command is its ``final_cmd``).

    """

    state: FloatArray
    episode: int
    step: int
    perturbation: dict[str, Any] | None = None
    episode_result: dict[str, Any] | None = None
    terminal: bool = False


@dataclass
class _Episode:
    index: int
    excursions: ExcursionTracker
    steps: int = 0
    score: float = 0.0
    perturbations: int = 0
    outcome: str | None = None


class Session:
    """Runs episodes of one world for the bridge node (see the module docstring)."""

    def __init__(self, world: World, regions: SafetyRegions,
                 params: SessionParams | None = None) -> None:
        """Drive ``world``; report extents and recoveries under ``regions``."""
        self.world = world
        self.regions = regions
        self.params = params or SessionParams()
        self._episode_seeds = np.random.default_rng(self.params.seed)
        self._perturb_rng = np.random.default_rng([self.params.seed, 1])
        self._demands: list[dict[str, Any] | None] = []
        self._schedule: tuple[int, dict[str, Any] | None] = (0, None)
        self._episode: _Episode | None = None
        self._state: FloatArray | None = None
        self.episodes_done = 0
        self.bad_commands = 0

    @property
    def episode(self) -> int:
        """Index of the running episode."""
        return self._episode.index if self._episode else 0

    @property
    def state(self) -> FloatArray | None:
        """The last state returned."""
        return None if self._state is None else self._state.copy()

    def request_perturbation(self, spec: dict[str, Any] | None = None) -> None:
        """Queue a perturbation for the next step (``spec``: see the world's ``perturb``)."""
        self._demands.append(dict(spec) if spec else None)

    def schedule(self, step: int, spec: dict[str, Any] | None = None) -> None:
        """Perturb every episode after its ``step``-th step (0: never), as ``spec`` says."""
        if step < 0:
            raise ConfigError(f'scheduled perturbation step must be >= 0, got {step}')
        self._schedule = (int(step), dict(spec) if spec else None)

    def start(self) -> Tick:
        """Start the first episode; return its first state."""
        return self._new_episode(0)

    def abort_episode(self) -> Tick:
        """Drop the running episode unreported (a ``~/reset``) and start the next one."""
        return self._new_episode(self.episode + 1)

    def _new_episode(self, index: int) -> Tick:
        seed = int(self._episode_seeds.integers(0, 2**31 - 1))
        self._state = self.world.reset(seed=seed)
        self._episode = _Episode(index, self.regions.tracker())
        self._episode.excursions.observe(self._state)
        return Tick(self._state.copy(), index, 0)

    def command(self, cmd: int) -> Tick:
        """Apply the command that answers the last state; return the next state to publish."""
        ep = self._episode
        if ep is None:
            raise InvalidInputError('command before start()')
        if ep.outcome is not None:
            finished = self._finish(ep, cmd)
            tick = self._new_episode(ep.index + 1)
            tick.episode_result = finished
            return tick
        action = self._valid(cmd)
        result = self.world.step(action)
        ep.steps += 1
        ep.score += result.reward
        state, outcome = result.state, result.outcome
        report = None
        if outcome is None and self._schedule[0] > 0 and ep.steps == self._schedule[0]:
            self._demands.insert(0, self._schedule[1])
        if outcome is None and (self._demands or (
                self.params.perturb_prob > 0.0
                and self._perturb_rng.random() < self.params.perturb_prob)):
            spec = self._demands.pop(0) if self._demands else None
            pert = self.world.perturb(self._perturb_rng, spec)
            state = pert.after
            report = self._report(ep, pert)
            outcome, reward = self.world.status()
            if outcome is not None:
                # Pushed off the grid or onto the goal: the outcome's reward replaces the step's.
                ep.score += reward - result.reward
        if outcome is None and ep.steps >= self.params.max_steps:
            outcome = 'timeout'
        self._state = state
        ep.excursions.observe(state, perturbed=report is not None)
        ep.outcome = outcome
        return Tick(state.copy(), ep.index, ep.steps, perturbation=report,
                    terminal=outcome is not None)

    def _valid(self, cmd: int) -> int:
        stop = self.world.stop_action
        try:
            action = int(cmd)
        except (TypeError, ValueError):
            action = stop - 1000
        if action != stop and not 0 <= action < self.world.n_actions:
            self.bad_commands += 1
            return stop
        return action

    def _report(self, ep: _Episode, pert: Perturbation) -> dict[str, Any]:
        ep.perturbations += 1
        after = pert.after
        return {
            'episode': ep.index, 'step': ep.steps, 'kind': pert.kind,
            'before': [float(v) for v in pert.before], 'after': [float(v) for v in after],
            'extent': self.regions.distance_to_safety(after),
            'legitimate': self.regions.is_legitimate(after),
            'magnitude': list(pert.magnitude),
        }

    def _finish(self, ep: _Episode, cmd: int) -> dict[str, Any]:
        ep.excursions.finish()
        self.episodes_done += 1
        return {
            'episode': ep.index, 'score': ep.score, 'steps': ep.steps, 'outcome': ep.outcome,
            'perturbations': ep.perturbations,
            'recoveries': sum(1 for e in ep.excursions.excursions if e.recovered),
            'excursions': [e.as_dict() for e in ep.excursions.excursions],
            'final_cmd': int(cmd),
        }


def to_json(payload: dict[str, Any], seq: int, stamp: float) -> str:
    """Serialise a report with its ``seq`` and ``stamp`` (sim seconds), as the topics carry."""
    return json.dumps({'seq': seq, 'stamp': stamp, **payload}, sort_keys=True)
