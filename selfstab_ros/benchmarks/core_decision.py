"""Benchmark: one stabilizer decision against |Psi|, KD-tree index vs the paper's linear scan.

The decision timed is the first of a recovery (the one that looks up eta), on 8-dimensional
continuous states and on 2-D grid states, for |Psi| = 10^3 .. 10^6. Both searches run in the same
process on the same model and queries; the table reports medians, p99 and the speed-up ratio,
and the KD-tree with ``target_tolerance`` eps = 0.5 (eta within 1.5x of the nearest distance).
"""
from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core import (
    MANHATTAN,
    Box,
    SafetyModel,
    SignStateChanges,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.core.stabilizer import membership_of_both
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig
from selfstab_ros.worlds.maze import MOVES, MazeLayout, maze_safety_model


def random_walks(n: int, rng: np.random.Generator, length: int = 1000) -> np.ndarray:
    """Return n states on random-walk trajectories (step 0.02) reflected into [-1, 1]^8.

    Visited states of a real robot lie along trajectories, a low-dimensional set; this is that
    case, beside the uniform cloud that is the index's worst case.
    """
    walks = max(1, n // length)
    starts = rng.uniform(-1, 1, size=(walks, 1, 8))
    steps = rng.normal(scale=0.02, size=(walks, length, 8))
    paths = starts + np.cumsum(steps, axis=1)
    paths = np.abs((paths + 1) % 4 - 2) - 1  # reflect into [-1, 1]
    return paths.reshape(-1, 8)[:n]


def continuous_model(n: int, rng: np.random.Generator, psi: str = 'uniform') -> SafetyModel:
    """An 8-D model: Psi of n states in the safe box [-1, 1]^8 (uniform or on trajectories).

    L is [-2, 2]^8: like the maze, the legitimate region is twice the safe one per dimension.
    """
    names = [f'x{i}' for i in range(8)]
    model = SafetyModel.empty(['a0', 'a1', 'a2', 'a3'], Box.from_bounds([-2] * 8, [2] * 8),
                              Box.from_bounds([-1] * 8, [1] * 8), MANHATTAN,
                              SignStateChanges.for_attributes(names, 1e-3))
    actions = rng.integers(0, 4, size=4000)
    model.omega.record_many(actions, rng.normal(size=(4000, 8)))
    if psi == 'uniform':
        model.visited.add_many(rng.uniform(-1, 1, size=(n, 8)))
    else:
        model.visited.add_many(random_walks(n, rng))
    return model


def grid_model(n: int, rng: np.random.Generator) -> SafetyModel:
    """A 2-D grid model whose Psi holds n distinct cells of a square safe region."""
    side = int(np.ceil(np.sqrt(n)))
    high = (side + 100, side + 100)
    model = maze_safety_model(MazeLayout('bench', side + 200, side + 200, (101, 101), high, high))
    moves = np.array(MOVES, dtype=float)
    actions = rng.integers(0, 4, size=4000)
    model.omega.record_many(actions, moves[actions])
    flat = rng.permutation(side * side)[:n]
    cells = np.stack([flat // side, flat % side], axis=1).astype(float) + 101
    model.visited.add_many(cells)
    return model


def queries(model: SafetyModel, count: int, rng: np.random.Generator) -> np.ndarray:
    """Legitimate states outside Z, where a decision must look up eta."""
    low = np.asarray(model.legitimate.low)  # type: ignore[attr-defined]
    high = np.asarray(model.legitimate.high)  # type: ignore[attr-defined]
    out = []
    while len(out) < count:
        s = rng.uniform(low, high)
        if model.changes.to_dict()['type'] == 'grid':
            s = np.round(s)
        if not model.is_safe(s):
            out.append(s)
    return np.asarray(out)


def time_decisions(stabilizer: Stabilizer, states: np.ndarray) -> np.ndarray:
    """Return the time in microseconds of the first decision of a recovery from each state."""
    times = np.empty(len(states))
    for i, s in enumerate(states):
        stabilizer.reset()
        t0 = time.perf_counter()
        stabilizer.step(s)
        times[i] = (time.perf_counter() - t0) * 1e6
    return times


def steady_step_us(stabilizer: Stabilizer, state: np.ndarray, count: int) -> float:
    """Median time in microseconds of ``stabilizer.step(state)``, over batches of 100 calls."""
    batches = []
    for _ in range(max(1, count // 100)):
        t0 = time.perf_counter()
        for _ in range(100):
            stabilizer.step(state)
        batches.append((time.perf_counter() - t0) * 1e4)
    return float(np.median(batches))


def _arbiter_stepper(stabilizer: Stabilizer, state: np.ndarray,
                     shortcut: bool = True) -> Callable[[], object]:
    """One supervisor control step through the Arbiter, as the node's callbacks make it.

    With ``trigger: state``: ``on_nominal`` then ``on_state`` (validation, the rule, the
    stabilizer's decision, the command), 20 ms apart.
    """
    arbiter = Arbiter(ArbiterConfig(trigger='state'), stabilizer, shortcut=shortcut)
    arbiter.set_active(True, 'active')
    clock = [0]

    def step() -> object:
        clock[0] += 20_000_000
        arbiter.on_nominal(clock[0], 0, payload=0)
        return arbiter.on_state(clock[0], state)
    return step


def batches_us(step: Callable[[], object], count: int) -> list[float]:
    """Us per call of ``step``, per batch of 100 calls (``count`` calls in all)."""
    times = []
    for _ in range(max(1, count // 100)):
        t0 = time.perf_counter()
        for _ in range(100):
            step()
        times.append((time.perf_counter() - t0) * 1e4)
    return times


def paired_us(before: Callable[[], object], after: Callable[[], object],
              count: int) -> tuple[list[float], list[float]]:
    """Us per call of two step functions, per batch of 100 calls, the batches alternating.

    Alternating keeps the load of a shared machine the same for both.
    """
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(max(1, count // 100)):
        for fn, out in ((before, times[0]), (after, times[1])):
            t0 = time.perf_counter()
            for _ in range(100):
                fn()
            out.append((time.perf_counter() - t0) * 1e4)
    return times


def fixed_overhead(count: int, rng: np.random.Generator) -> list[dict[str, float | str]]:
    """Return the fixed per-decision cost: a safe step, and a recovering step that nudges.

    The recovering state is held outside Z, so every step is a nudge of one recovery (no
    target lookup). Each step is timed on the Stabilizer alone and through the Arbiter. The
    safe step's region test (the stabilizer's list-based membership) is timed beside the plain
    ``Region.contains`` it stands in for, in alternating batches of the same run.
    """
    grid = grid_model(10**4, rng)
    cont = continuous_model(10**4, rng, 'walks')
    s = rng.uniform(-1, 1, size=(4000, 8))  # recorded transitions: the push test runs
    cont.transitions.add_many(s, rng.integers(0, 4, size=4000),
                              s + rng.normal(size=(4000, 8)) * 0.01)
    rows: list[dict[str, float | str]] = []
    for kind, model, safe, outside in (
            ('2-D grid', grid, np.array([150.0, 150.0]), np.array([50.0, 150.0])),
            ('8-D', cont, np.zeros(8), np.full(8, 1.5))):
        both = membership_of_both(model.legitimate, model.safe)
        values = safe.tolist()
        plain, fast = paired_us(
            lambda m=model, x=safe: m.legitimate.contains(x) and m.safe.contains(x),
            lambda f=both, v=values, x=safe: f(v, x), count)
        for strategy in ('greedy', 'lookahead'):
            config = StabilizerConfig(strategy=strategy)
            safe_stab, rec_stab = Stabilizer(model, config), Stabilizer(model, config)
            rec_stab.step(outside)
            rec_arbiter = _arbiter_stepper(Stabilizer(model, config), outside)
            rec_arbiter()
            whole, repeat = paired_us(
                _arbiter_stepper(Stabilizer(model, config), safe, shortcut=False),
                _arbiter_stepper(Stabilizer(model, config), safe), count)
            row: dict[str, float | str] = dict(
                states=kind, strategy=strategy, region_plain_us=float(np.median(plain)),
                region_fast_us=float(np.median(fast)), rule_us=float(np.median(whole)),
                shortcut_us=float(np.median(repeat)))
            for what, fn in (
                    ('safe_us', lambda st=safe_stab, x=safe: st.step(x)),
                    ('recovering_us', lambda st=rec_stab, x=outside: st.step(x)),
                    ('arbiter_recovering_us', rec_arbiter)):
                row[what] = float(np.median(batches_us(fn, count)))
            rows.append(row)
    return rows


@dataclass(frozen=True)
class Options:
    """What to time: the |Psi| sizes, decisions per cell, the seed, the fixed cost alone."""

    sizes: tuple[int, ...] = (10**3, 10**4, 10**5, 10**6)
    queries: int = 300
    seed: int = 0
    overhead_only: bool = False


@dataclass(frozen=True)
class Result:
    """The rows measured: the fixed cost per decision, then decision time against |Psi|."""

    overhead: tuple[dict[str, float | str], ...]
    decisions: tuple[dict[str, Any], ...]


OVERHEAD_HEADER = (
    'Fixed cost per decision in us, medians of batches of 100. The safe step has two fast '
    'paths, each timed beside what it stands in for, alternating in one run: the region '
    "test (Region.contains -> the stabilizer's list-based test) and the safe step through "
    'the Arbiter (the whole rule -> the safe-state shortcut):\n'
    '| states | strategy | region test | safe step | recovering (nudge) step '
    '| safe, through the Arbiter: rule -> shortcut | recovering, through the Arbiter |\n'
    '|---|---|---|---|---|---|---|')
DECISION_HEADER = (
    '| states | |Psi| | KD-tree median us | KD-tree p99 us | linear median us | '
    'linear p99 us | speed-up (median) | KD-tree eps=0.5 median us | its speed-up |\n'
    '|---|---|---|---|---|---|---|---|---|')


def overhead_line(r: dict[str, float | str]) -> str:
    """Return the markdown row of one :func:`fixed_overhead` row."""
    plain, fast = float(r['region_plain_us']), float(r['region_fast_us'])
    whole, repeat = float(r['rule_us']), float(r['shortcut_us'])
    cells = [f'{plain:.2f} -> {fast:.2f}: {plain / fast:.1f}x',
             f"{float(r['safe_us']):.1f}", f"{float(r['recovering_us']):.1f}",
             f'{whole:.1f} -> {repeat:.1f}: {whole / repeat:.1f}x',
             f"{float(r['arbiter_recovering_us']):.1f}"]
    return f"| {r['states']} | {r['strategy']} | {' | '.join(cells)} |"


def decision_line(row: dict[str, Any]) -> str:
    """Return the markdown row of one decision-time row."""
    return (f"| {row['states']} | {row['psi']:.0e} | {row['kd_median_us']:.1f} | "
            f"{row['kd_p99_us']:.1f} | {row['linear_median_us']:.1f} | "
            f"{row['linear_p99_us']:.1f} | {row['speedup']:.0f}x | "
            f"{row['approx_median_us']:.1f} | {row['approx_speedup']:.0f}x |")


def decision_row(kind: str, n: int, build: Callable[[int, np.random.Generator], SafetyModel],
                 queries_per_cell: int, rng: np.random.Generator) -> dict[str, Any]:
    """Time the first decision of a recovery at |Psi| = n: KD-tree, eps = 0.5, linear scan.

    Raises :class:`RuntimeError` if the KD-tree and the linear scan disagree on eta's distance.
    """
    model = build(n, rng)
    t0 = time.perf_counter()
    kd = Stabilizer(model, StabilizerConfig(target_search='kdtree'))
    build_s = time.perf_counter() - t0
    linear = Stabilizer(model, StabilizerConfig(target_search='linear'))
    qs = queries(model, queries_per_cell, rng)
    for s in qs[:5]:  # agree on the distance to eta before timing anything
        d_kd = kd.target_for(s)[1]
        d_lin = linear.target_for(s)[1]
        if not np.isclose(d_kd, d_lin):
            raise RuntimeError(f'KD-tree and linear scan disagree at {s}')
    t_kd = time_decisions(kd, qs)
    approx = Stabilizer(model, StabilizerConfig(target_tolerance=0.5))
    t_approx = time_decisions(approx, qs)
    n_lin = max(10, min(queries_per_cell, int(2e7 // max(n, 1))))
    t_lin = time_decisions(linear, qs[:n_lin])
    row: dict[str, Any] = dict(
        states=kind, psi=n, kd_median_us=np.median(t_kd), kd_p99_us=np.percentile(t_kd, 99),
        linear_median_us=np.median(t_lin), linear_p99_us=np.percentile(t_lin, 99),
        index_build_s=build_s)
    row['speedup'] = row['linear_median_us'] / row['kd_median_us']
    row['approx_median_us'] = float(np.median(t_approx))
    row['approx_speedup'] = row['linear_median_us'] / row['approx_median_us']
    return row


def run(options: Options, echo: Callable[[str], None] | None = None) -> Result:
    """Measure the fixed cost table, then (unless ``overhead_only``) decision time vs |Psi|.

    ``echo`` receives each table line as soon as it is measured (the command prints them).
    """
    say = echo or (lambda line: None)
    rng = np.random.default_rng(options.seed)
    say(OVERHEAD_HEADER)
    overhead = fixed_overhead(20 * options.queries, rng)
    for r in overhead:
        say(overhead_line(r))
    if options.overhead_only:
        return Result(tuple(overhead), ())
    rows = []
    say(DECISION_HEADER)
    builds: tuple[tuple[str, Callable[[int, np.random.Generator], SafetyModel]], ...] = (
        ('8-D, Psi on trajectories', lambda n, r: continuous_model(n, r, 'walks')),
        ('8-D, Psi uniform (worst case)', continuous_model), ('2-D grid', grid_model))
    for kind, build in builds:
        for n in options.sizes:
            rows.append(decision_row(kind, n, build, options.queries, rng))
            say(decision_line(rows[-1]))
    return Result(tuple(overhead), tuple(rows))


def write_files(rows: Sequence[dict[str, Any]], out: Path) -> tuple[Path, Path]:
    """Write ``core_decision.csv`` and ``core_decision.png`` into ``out``; return both paths."""
    out.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = out / 'core_decision.csv', out / 'core_decision.png'
    with open(csv_path, 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    _plot(list(rows), png_path)
    return csv_path, png_path


def target_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Return whether the targets at |Psi| = 10^6 are met, one line per model and search."""
    lines = []
    for r in (r for r in rows if r['psi'] >= 10**6):
        for label, median, speedup in (('exact', r['kd_median_us'], r['speedup']),
                                       ('eps=0.5', r['approx_median_us'], r['approx_speedup'])):
            ok = median < 100 and speedup >= 100
            lines.append(f"target at |Psi| = 10^6 (median < 100 us, >= 100x linear), {label}, "
                         f"{r['states']}: {'met' if ok else 'NOT met'}")
    return lines


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for kind in dict.fromkeys(r['states'] for r in rows):
        sel = [r for r in rows if r['states'] == kind]
        ax.loglog([r['psi'] for r in sel], [r['kd_median_us'] for r in sel], 'o-',
                  label=f'{kind}: KD-tree')
        ax.loglog([r['psi'] for r in sel], [r['linear_median_us'] for r in sel], 's--',
                  label=f'{kind}: linear scan (paper)')
    ax.set_xlabel('|Psi| (visited states)')
    ax.set_ylabel('decision time, median (us)')
    ax.set_title('Stabilizer decision time vs |Psi|')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
