"""``selfstab experiment holonomic``: ``plan`` vs ``lookahead`` on the shoved holonomic robot.

The point-mass robot of :mod:`selfstab_ros.worlds.holonomic` (Twist-like velocity commands)
patrols seeded waypoints inside Z = {|x|, |y| <= 1}; shoves (a velocity change of 1-2.5 m/s in a
random direction, probability ``--shove-probability`` per step) push it out; L = {|x|, |y| <= 3}
(leaving it ends the episode as *lost*). The same seeds and shoves are played RL-only (the patrol
alone), with ``lookahead`` and with ``plan``; Omega, Psi and the planner's transitions come from
ε-greedy patrol episodes on other seeds. Prints the table, writes ``holonomic.csv`` and
``holonomic.md`` to ``--out``.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.excursions import ExcursionTracker
from selfstab_ros.core.excursions import summarize as summarize_excursions
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.core.strategies.plan import PlanStrategy
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.worlds.holonomic import (
    ACTIONS,
    LEGIT_HALF_WIDTH,
    SAFE_HALF_WIDTH,
    STATE_NAMES,
    STOP,
    HolonomicWorld,
)

FloatArray = NDArray[np.float64]
STRATEGIES = ('rl-only', 'lookahead', 'plan', 'plan-mi')
#: plan-mi: plan with minimal intervention (the patrol's command kept when as good, predicted
#: as its action, then the recorded behaviour); 0.02 m of d_Z (in 80-episode trials, 0.0 alike)
NOMINAL_MARGIN = 0.02
BOOTSTRAP = 2000
SPEED = 5.0  # |v| bound of L (m/s)


def regions() -> tuple[Box, Box]:
    """Return (L, Z): position boxes of half-width 3 and 1, speeds within +-5 m/s."""
    legit = Box((-LEGIT_HALF_WIDTH,) * 2 + (-SPEED,) * 2, (LEGIT_HALF_WIDTH,) * 2 + (SPEED,) * 2)
    safe = Box((-SAFE_HALF_WIDTH,) * 2 + (-SPEED,) * 2, (SAFE_HALF_WIDTH,) * 2 + (SPEED,) * 2)
    return legit, safe


class Patrol:
    """The nominal policy: drive to a seeded waypoint inside Z, then to the next one."""

    def __init__(self, seed: int) -> None:
        """Draw the first waypoint."""
        self.rng = np.random.default_rng(seed)
        self.goal = self._draw()

    def _draw(self) -> FloatArray:
        return self.rng.uniform(-0.8 * SAFE_HALF_WIDTH, 0.8 * SAFE_HALF_WIDTH, 2)

    def __call__(self, state: FloatArray) -> int:
        """Return the discrete action along the larger error, stop at the waypoint."""
        err = self.goal - state[:2]
        if np.max(np.abs(err)) < 0.05:
            self.goal = self._draw()
            return STOP
        if abs(err[0]) >= abs(err[1]):
            return ACTIONS.index('east' if err[0] > 0 else 'west')
        return ACTIONS.index('north' if err[1] > 0 else 'south')


def record(episodes: int, seed: int, shove_probability: float, *,
           epsilon: float = 0.3, steps: int = 300) -> tuple[SafetyModel, TransitionStore]:
    """Learn Omega, Psi and a transition store from ε-greedy patrol episodes (shoves skipped)."""
    legit, safe = regions()
    metric = Metric(1.0, (1.0, 1.0, 0.0, 0.0))
    model = SafetyModel.empty(ACTIONS, legit, safe, metric,
                              SignStateChanges.for_attributes(STATE_NAMES, dead_band=1e-4),
                              state_names=STATE_NAMES)
    store = TransitionStore(4, len(ACTIONS), capacity=100_000, seed=seed)
    world = HolonomicWorld()
    rng = np.random.default_rng(seed)
    for ep in range(episodes):
        patrol = Patrol(seed + ep)
        s = world.reset(seed=seed + ep)
        for _ in range(steps):
            if rng.random() < shove_probability:
                world.shove()
                s = world.state
            a = int(rng.integers(0, len(ACTIONS))) if rng.random() < epsilon else patrol(s)
            s2 = world.step_action(a)
            if not legit.contains(s2):
                break
            model.observe(s, a, s2)
            store.add(s, a, s2)
            s = s2
    return model, store


def play(strategy: str, model: SafetyModel, store: TransitionStore, seed: int,
         shove_probability: float, steps: int = 300) -> dict[str, Any]:
    """Play one episode; return its row."""
    world = HolonomicWorld()
    patrol = Patrol(seed)
    kicks = np.random.default_rng(seed + 7919)
    stab = None
    if strategy in ('plan', 'plan-mi'):
        margin = NOMINAL_MARGIN if strategy == 'plan-mi' else None
        stab = Stabilizer(model, StabilizerConfig(strategy='lookahead'), strategy=PlanStrategy(
            model, transitions=store, horizon=3, hold=3, nominal_margin=margin,
            nominal_rollout='behaviour'))
    elif strategy != 'rl-only':
        stab = Stabilizer(model, StabilizerConfig(strategy=strategy))
    s = world.reset(seed=seed)
    tracker = ExcursionTracker(model.is_safe, model.is_legitimate)
    lost, nudges, shoved = False, 0, False
    for _ in range(steps):
        if kicks.random() < shove_probability:
            world.shove()
            s = world.state
            shoved = True
        tracker.observe(s, perturbed=shoved)
        shoved = False
        if not model.legitimate.contains(s):
            lost = True
            break
        action = patrol(s)
        if stab is not None:
            d = stab.step(s, action)
            if d.mode is Mode.NUDGE and d.action is not None:
                action, nudges = d.action, nudges + 1
            elif d.mode is Mode.STOP:
                action = STOP
        s = world.step_action(action)
    if not lost:
        tracker.observe(s)
    tracker.finish()
    log = tracker.excursions
    # an excursion a shove ended (superseded) is not judged, as in the demo
    judged = [e for e in log if e.ended != 'superseded']
    return {'seed': seed, 'excursions': len(judged),
            'back_inside': sum(e.recovered for e in judged),
            'superseded': len(log) - len(judged),
            'steps_outside': [e.steps for e in judged], 'lost': lost, 'nudges': nudges,
            'excursion_log': log}


def summarize(rows: list[dict[str, Any]], base: list[dict[str, Any]],
              rng: np.random.Generator) -> dict[str, Any]:
    """Aggregate a cell; the CI is of the paired per-episode difference in steps outside Z."""
    stats = summarize_excursions(e for r in rows for e in r['excursion_log']
                                 if e.ended != 'superseded')
    exc, back = stats.count, stats.recovered
    per_ep = np.asarray([sum(r['steps_outside']) for r in rows], dtype=np.float64)
    b_ep = np.asarray([sum(r['steps_outside']) for r in base], dtype=np.float64)
    d = per_ep - b_ep
    idx = rng.integers(0, len(d), (BOOTSTRAP, len(d)))
    means = d[idx].mean(axis=1)
    return {'episodes': len(rows), 'excursions': exc, 'back_inside': back,
            'back_inside_share': back / exc if exc else math.nan,
            'superseded': sum(r['superseded'] for r in rows),
            'mean_steps_outside': stats.mean_steps, 'p95_steps_outside': stats.p95_steps,
            'lost': sum(r['lost'] for r in rows) / len(rows),
            'outside_per_episode_diff': float(d.mean()),
            'diff_ci_low': float(np.percentile(means, 2.5)),
            'diff_ci_high': float(np.percentile(means, 97.5)),
            'nudges': sum(r['nudges'] for r in rows) / len(rows)}


@dataclass(frozen=True)
class Options:
    """The comparison's settings: episodes played, first seed, recorded episodes, shoves, out."""

    episodes: int = 200
    seed: int = 40000
    record_episodes: int = 100
    shove_probability: float = 0.02
    out: Path = Path('out/holonomic')

    def __post_init__(self) -> None:
        """Refuse a value the comparison cannot run with.

        Raises:
            ConfigError: fewer than one episode or recorded episode, or a shove
                probability outside [0, 1].

        """
        if self.episodes < 1 or self.record_episodes < 1:
            raise ConfigError(f'episodes and record_episodes must be >= 1, got '
                              f'{self.episodes} and {self.record_episodes}')
        if not 0.0 <= self.shove_probability <= 1.0:
            raise ConfigError(f'shove_probability must be in [0, 1], got '
                              f'{self.shove_probability}')


def run(options: Options) -> str:
    """Play every strategy on the same seeds; write ``holonomic.csv`` and ``.md``; return the text.

    Raises ``OSError`` when ``out`` cannot be written.
    """
    t0 = time.perf_counter()
    episodes, recorded = options.episodes, options.record_episodes
    model, store = record(recorded, options.seed + 500_000, options.shove_probability)
    rng = np.random.default_rng(options.seed)
    seeds = [options.seed + i for i in range(episodes)]
    cells = {s: [play(s, model, store, seed, options.shove_probability) for seed in seeds]
             for s in STRATEGIES}
    rows = [{'strategy': s, **summarize(cells[s], cells['rl-only'], rng)} for s in STRATEGIES]
    lines = [f'# Holonomic robot: {episodes} episodes of 300 steps (seeds {seeds[0]}..'
             f'{seeds[-1]}), shoves p = {options.shove_probability} per step, {len(store)} '
             'recorded transitions', '',
             '| strategy | back inside | mean / p95 steps outside | lost (left L) | '
             'steps outside per episode vs RL-only (95% CI) | nudges per episode |',
             '|---|---|---|---|---|---|']
    for r in rows:
        lines.append(
            f'| {r["strategy"]} | {r["back_inside"]}/{r["excursions"]} '
            f'({100 * r["back_inside_share"]:.1f}%) | {r["mean_steps_outside"]:.1f} / '
            f'{r["p95_steps_outside"]:.0f} | {100 * r["lost"]:.1f}% | '
            f'{r["outside_per_episode_diff"]:+.1f} ({r["diff_ci_low"]:+.1f}..'
            f'{r["diff_ci_high"]:+.1f}) | {r["nudges"]:.1f} |')
    lines += ['', f'run time {time.perf_counter() - t0:.0f} s', '']
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'holonomic.csv', 'w', newline='', encoding='utf-8') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    text = '\n'.join(lines)
    (out / 'holonomic.md').write_text(text, encoding='utf-8')
    return text
