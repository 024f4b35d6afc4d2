"""Greedy (the paper) against the field strategy on random walled mazes, with action slip.

For each of ``--mazes`` generated 20x20 layouts, every legitimate unsafe cell is a start; each
strategy drives the robot back until Z holds, the robot leaves the grid, or a nudge budget runs
out (a stall). Under action slip the executed action is, with probability ``slip``, a uniformly
random one. Reported per strategy and slip: recovery rate over the starts from which a path
exists, mean steps and their ratio to the BFS optimum, and how failures happened.
"""
from __future__ import annotations

import csv
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core import ConfigError, SafetyModel, Stabilizer, StabilizerConfig
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Kind
from selfstab_ros.worlds.maze import (
    MazeLayout,
    bfs_distances,
    generate_layout,
    maze_safety_model,
)


def learned_model(layout: MazeLayout, rng: np.random.Generator, steps: int = 4000) -> SafetyModel:
    """Omega and Psi from a random walk inside the safe square, walls included (as training)."""
    model = maze_safety_model(layout)
    cell = layout.safe_cells[int(rng.integers(len(layout.safe_cells)))]
    actions = rng.integers(0, 4, size=steps)
    deltas = np.zeros((steps, 2))
    for i, a in enumerate(actions):
        nxt = layout.move(cell, int(a))
        if not layout.is_safe(nxt):
            nxt = cell  # training stays in the safe square
        deltas[i] = (nxt[0] - cell[0], nxt[1] - cell[1])
        cell = nxt
    model.omega.record_many(actions, deltas)
    model.visited.add_many(np.asarray(layout.safe_cells, dtype=float))
    return model


def recover(stabilizer: Stabilizer, layout: MazeLayout, start: tuple[int, int], slip: float,
            rng: np.random.Generator, budget: int) -> tuple[str, int]:
    """Run one recovery; return (outcome, nudges) with outcome recovered/left_grid/stalled.

    The node's rule decides (the arbiter in lock step); the nominal plays no part: the
    recovery ends when the nominal would be passed through again.
    """
    arbiter = Arbiter(ArbiterConfig(trigger='paired'), stabilizer)
    arbiter.set_active(True, 'active')
    arbiter.reset()
    cell, nudges = start, 0
    while True:
        command = arbiter.step(np.asarray(cell, dtype=float))
        if command.kind is Kind.NOMINAL:
            return 'recovered', nudges
        if command.kind is Kind.STOP:
            return ('left_grid' if command.stop_kind == 'illegitimate' else 'stalled'), nudges
        if command.kind is not Kind.ACTION:
            continue  # the hold command: the robot stays
        if nudges >= budget:
            return 'stalled', nudges
        action = command.action if rng.random() >= slip else int(rng.integers(4))
        nudges += 1
        cell = layout.move(cell, int(action))
        if not layout.in_grid(cell):
            return 'left_grid', nudges


def run(mazes: int, slips: Sequence[float], braid: float, seed: int) -> list[dict[str, Any]]:
    """Run every (maze, start, strategy, slip) recovery; return one row per recovery."""
    rows: list[dict[str, Any]] = []
    for m in range(mazes):
        layout = generate_layout(seed + m, name=f'random{m}', braid=braid)
        rng = np.random.default_rng(seed + 1000 + m)
        model = learned_model(layout, rng)
        optimum = bfs_distances(layout)
        starts = [c for c in layout.cells if not layout.is_safe(c) and np.isfinite(optimum[c])]
        budget = 100  # 10x the longest optimal recovery here; greedy stalls for ever
        for slip in slips:
            for strategy in ('greedy', 'field'):
                # No pushes here, so without slip one bump proves a wall; with slip a slipped
                # action that went nowhere is not a wall, so ask for more evidence.
                config = StabilizerConfig(strategy=strategy, block_after=1 if slip == 0 else 3)
                stabilizer = Stabilizer(model, config)  # one robot per maze: it keeps learning
                order = rng.permutation(len(starts))
                for i in order:
                    start = starts[int(i)]
                    outcome, nudges = recover(stabilizer, layout, start, slip, rng, budget)
                    rows.append(dict(maze=m, walls=len(layout.walls), slip=slip,
                                     strategy=strategy, start_row=start[0], start_col=start[1],
                                     extent=layout.distance_to_safety(start),
                                     optimum=int(optimum[start]), outcome=outcome,
                                     steps=nudges))
    return rows


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Aggregate per (slip, strategy)."""
    out = []
    keys = sorted({(r['slip'], r['strategy']) for r in rows})
    for slip, strategy in keys:
        sel = [r for r in rows if r['slip'] == slip and r['strategy'] == strategy]
        ok = [r for r in sel if r['outcome'] == 'recovered']
        out.append(dict(
            slip=slip, strategy=strategy, starts=len(sel),
            recovered_pct=100.0 * len(ok) / len(sel),
            stalled_pct=100.0 * sum(r['outcome'] == 'stalled' for r in sel) / len(sel),
            left_grid_pct=100.0 * sum(r['outcome'] == 'left_grid' for r in sel) / len(sel),
            mean_steps=float(np.mean([r['steps'] for r in ok])) if ok else float('nan'),
            mean_optimum=float(np.mean([r['optimum'] for r in ok])) if ok else float('nan'),
            steps_over_optimum=float(np.mean([r['steps'] / max(r['optimum'], 1) for r in ok]))
            if ok else float('nan')))
    return out


def table(summary: list[dict[str, Any]]) -> str:
    """Markdown table of the summary."""
    lines = ['| slip | strategy | starts | recovered | stalled | left grid | mean steps | '
             'mean BFS optimum | steps / optimum |', '|---|---|---|---|---|---|---|---|---|']
    for s in summary:
        lines.append(f"| {s['slip']:.2f} | {s['strategy']} | {s['starts']} | "
                     f"{s['recovered_pct']:.1f}% | {s['stalled_pct']:.1f}% | "
                     f"{s['left_grid_pct']:.1f}% | {s['mean_steps']:.2f} | "
                     f"{s['mean_optimum']:.2f} | {s['steps_over_optimum']:.2f} |")
    return '\n'.join(lines)


def plot(summary: list[dict[str, Any]], path: Path) -> None:
    """Bar chart of recovery rate per strategy and slip."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    slips = sorted({s['slip'] for s in summary})
    fig, ax = plt.subplots(figsize=(6, 3.5))
    width = 0.38
    for k, strategy in enumerate(('greedy', 'field')):
        values = [next(s['recovered_pct'] for s in summary
                       if s['slip'] == slip and s['strategy'] == strategy) for slip in slips]
        ax.bar(np.arange(len(slips)) + (k - 0.5) * width, values, width,
               label='greedy (paper)' if strategy == 'greedy' else 'field (ours)')
    ax.set_xticks(np.arange(len(slips)), [f'slip {s:.2f}' for s in slips])
    ax.set_ylabel('recovered (% of recoverable starts)')
    ax.set_ylim(0, 125)
    ax.set_yticks(range(0, 101, 20))
    ax.set_title('Recovery on random walled 20x20 mazes')
    ax.legend(loc='upper left', ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@dataclass(frozen=True)
class StrategiesRun:
    """What :func:`run_experiment` did: every recovery, the summary rows, the run time."""

    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    seconds: float


def run_experiment(mazes: int, slips: Sequence[float], braid: float, seed: int,
                   out: Path) -> StrategiesRun:
    """Run the comparison and write recoveries.csv, summary.csv and the PNG into ``out``."""
    if any(not 0 <= s <= 1 for s in slips):
        raise ConfigError(f'slip values must be in [0, 1], got {list(slips)}')
    if mazes < 1:
        raise ConfigError(f'mazes must be >= 1, got {mazes}')
    t0 = time.perf_counter()
    rows = run(mazes, slips, braid, seed)
    summary = summarize(rows)
    elapsed = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    for name, data in (('recoveries.csv', rows), ('summary.csv', summary)):
        with open(out / name, 'w', newline='') as fh:
            writer = csv.DictWriter(fh, fieldnames=list(data[0]))
            writer.writeheader()
            writer.writerows(data)
    plot(summary, out / 'recovery_by_strategy.png')
    return StrategiesRun(rows, summary, elapsed)
