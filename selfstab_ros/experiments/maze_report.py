"""Reporting of the maze experiment: the table beside the paper's Table 3, CSV files, figures.

It takes the experiment's results (:mod:`selfstab_ros.experiments.maze_results`) and never
imports the experiment, which calls it.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.experiments.maze_results import SCENARIOS, ScenarioResult
from selfstab_ros.worlds.maze import MazeParams

#: the paper's Table 3 (Maze, 5000 episodes, p = 0.05): RL + SS, RL only, no perturbations.
PAPER_TABLE3 = {
    'max': (1000, 1000, 1000), 'min': (424, -1977, 938), 'mean': (946, -80, 973),
    'std': (54, 1035, 19), 'recovery %': ('100', '36', 'n/a'),
}

def _fmt(value: Any, digits: int = 0) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, float):
        return f'{value:.{digits}f}'
    return str(value)


def results_table(results: list[ScenarioResult], layout: str) -> str:
    """Return the markdown table of one layout, with the paper's Table 3 beside it."""
    stats = {r.scenario: r.stats() for r in results if r.layout == layout}
    order = [s for s in SCENARIOS if s in stats]
    head = '| metric | ' + ' | '.join(SCENARIOS[s] for s in order)
    paper = layout == 'open'
    if paper:
        head += ' | paper RL + SS | paper RL only | paper no pert. |'
    else:
        head += ' |'
    lines = [head, '|---|' + '---:|' * (len(order) + (3 if paper else 0))]
    rows = [('max', 'max', 0), ('min', 'min', 0), ('mean', 'mean', 1), ('std', 'std', 1),
            ('recovery %', 'recovery_pct', 1),
            ('of the recovered: pushed back into Z by luck', 'pushed_back', 0),
            ('self-stabilization % (no further push)', 'self_stabilized_pct', 1),
            ('self-stabilization % of recoverable', 'self_stabilized_of_recoverable_pct', 1),
            ('perturbations into the ring', 'ring_perturbations', 0),
            ('perturbations off the grid', 'off_grid_perturbations', 0),
            ('pushed from Z and self-stabilized (rows below)', 'fresh_self_stabilized', 0),
            ('mean recovery time', 'mean_recovery_time', 2),
            ('mean extent', 'mean_extent', 2),
            ('mean BFS optimum', 'mean_bfs_optimum', 2),
            ('recovery time == extent %', 'time_equals_extent_pct', 1),
            ('recovery time == BFS optimum %', 'time_equals_optimum_pct', 1),
            ('slope of recovery time vs extent', 'slope', 2),
            ('blocked edges learned online', 'blocked_edges_learned', 0),
            ('episodes: goal / illegitimate / timeout', 'outcomes', 0)]
    for label, key, digits in rows:
        cells = []
        for s in order:
            value = stats[s].get(key)
            if key == 'outcomes':
                value = ' / '.join(str(v) for v in value.values())
            if s == 'no_perturbations' and key != 'outcomes' and stats[s]['perturbations'] == 0 \
                    and label not in ('max', 'min', 'mean', 'std'):
                value = None
            cells.append(_fmt(value, digits))
        line = f'| {label} | ' + ' | '.join(cells)
        if paper:
            ref = PAPER_TABLE3.get(label)
            line += ' | ' + ' | '.join(str(v) for v in ref) if ref else ' |  |  | '
        lines.append(line + ' |')
    return '\n'.join(lines)


def write_csv(results: list[ScenarioResult], out: Path) -> tuple[Path, Path]:
    """Write every episode and every perturbation as CSV."""
    episodes_path, perturbations_path = out / 'episodes.csv', out / 'perturbations.csv'
    with open(episodes_path, 'w', newline='', encoding='utf-8') as fh:
        writer = csv.writer(fh)
        writer.writerow(['layout', 'scenario', 'episode', 'score', 'steps', 'outcome',
                         'perturbations', 'ring_perturbations', 'recovered'])
        for r in results:
            for e in r.episodes:
                writer.writerow([e.layout, e.scenario, e.episode, f'{e.score:g}', e.steps,
                                 e.outcome, e.perturbations, e.ring_perturbations, e.recovered])
    with open(perturbations_path, 'w', newline='', encoding='utf-8') as fh:
        writer = csv.writer(fh)
        writer.writerow(['layout', 'scenario', 'episode', 'step', 'before_row', 'before_col',
                         'after_row', 'after_col', 'extent', 'legitimate', 'in_ring',
                         'from_safe', 'outcome', 'resolved_step', 'recovery_time',
                         'bfs_optimum', 'interrupted', 'recoverable', 'self_stabilized',
                         'stabilization_time'])
        for r in results:
            for p in r.perturbations:
                writer.writerow([p.layout, p.scenario, p.episode, p.step, *p.before, *p.after,
                                 p.extent, int(p.legitimate), int(p.in_ring), int(p.from_safe),
                                 p.outcome, '' if p.resolved_step is None else p.resolved_step,
                                 '' if p.recovery_time is None else p.recovery_time,
                                 '' if not math.isfinite(p.bfs_optimum) else int(p.bfs_optimum),
                                 int(p.interrupted), int(p.recoverable), p.self_stabilized,
                                 '' if p.stabilization_time is None else p.stabilization_time])
    return episodes_path, perturbations_path


_STYLE = {'no_perturbations': ('tab:green', '-'), 'rl_only': ('tab:red', '-'),
          'rl_ss_greedy': ('tab:blue', '-'), 'rl_ss_field': ('tab:orange', '--')}


def write_figures(results: list[ScenarioResult], out: Path, shown: int = 20) -> list[Path]:
    """Write Fig. 1a (scores of ``shown`` episodes) and Fig. 1b (recovery time vs extent)."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    paths = []
    for layout in dict.fromkeys(r.layout for r in results):
        mine = [r for r in results if r.layout == layout]
        fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=90)
        for r in mine:
            color, style = _STYLE[r.scenario]
            scores = [e.score for e in r.episodes[:shown]]
            ax.plot(range(1, len(scores) + 1), scores, style, color=color, marker='o',
                    markersize=3, label=SCENARIOS[r.scenario])
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.set_xlabel('episode')
        ax.set_ylabel('score')
        ax.set_title(f'Fig. 1a: scores in the maze ({layout}), first {shown} episodes')
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f'maze_{layout}_scores.png'
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)

        fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=90)
        top = 1
        for r in mine:
            clean = [p for p in r.perturbations
                     if p.self_stabilized == 'recovered' and p.from_safe]
            if r.scenario == 'no_perturbations' or not clean:
                continue
            color, style = _STYLE[r.scenario]
            extents = sorted({p.extent for p in clean})
            means = [float(np.mean([p.stabilization_time for p in clean if p.extent == x]))
                     for x in extents]
            share = r.stats()['self_stabilized_pct']
            ax.plot(extents, means, style, color=color, marker='o',
                    label=f'{SCENARIOS[r.scenario]} (self-stabilized {share:.0f}%)')
            top = max(top, *extents)
            if r.scenario == 'rl_ss_field' and layout != 'open':
                optimum = [float(np.mean([p.bfs_optimum for p in clean if p.extent == x]))
                           for x in extents]
                ax.plot(extents, optimum, ':', color='black', marker='x',
                        label='BFS optimum (same perturbations)')
        ax.plot([0, top], [0, top], color='gray', linewidth=1, label='y = x')
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.set_xlabel('extent of perturbation (d_Z right after it)')
        ax.set_ylabel('mean recovery time [steps]\n(pushed from Z, no further push)')
        ax.set_title(f'Fig. 1b: recovery time vs extent ({layout})')
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f'maze_{layout}_recovery.png'
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def report(results: list[ScenarioResult], *, episodes: int, seed: int, params: MazeParams,
           seconds: float) -> str:
    """Return the markdown report: settings, one table per layout, timing."""
    p = params
    lines = [f'# Maze deployment: {episodes} episodes per scenario, seed {seed}',
             '', f'p = {p.perturb_prob}, displacement 1..{p.perturb_max} cells in a uniform '
             f'direction, step limit {p.step_limit}; run time {seconds:.1f} s.', '']
    for layout in dict.fromkeys(r.layout for r in results):
        lines += [f'## Layout `{layout}`', '', results_table(results, layout), '']
    return '\n'.join(lines)
