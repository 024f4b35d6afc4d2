"""``selfstab experiment lander``: the paper's Lunar Lander experiment (section 4, 5.3, Fig. 2).

An artificial safety constraint ``-lambda <= x <= lambda`` (Z: a Box bounding only x; L: the
environment's bounds) and stabilizing nudges every nu steps, swept over a lambda x nu grid with
the same episode seeds in every cell; RL-only (no supervisor) is the baseline. Each sweep
*variant* is a nominal policy (the shipped DQN, Gymnasium's heuristic), a recovery strategy
(``greedy``: the paper's Algorithm 1; ``lookahead``: ours, one-step prediction from Omega's mean
change per action) and the metric's weights (``x``: only x counts; ``all``: every attribute,
standardised by its spread over Psi). A last part turns random lateral gusts on and compares
score and recovery with and without the supervisor.

Outputs in ``--out`` (default ``out/lander``): ``lander_sweep.csv`` (one row per cell),
``lander_episodes.csv``, ``lander_sweep.md``, ``lander_fig2_<policy>.png``,
``lander_heatmap_<policy>.png``, ``lander_gusts.csv`` and ``lander_summary.json``.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, Region
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.learning.lander_envs import (
    STATE_NAMES,
    Gust,
    heuristic_policy,
    legitimate_region,
    make_env,
)
from selfstab_ros.learning.lander_rollout import EpisodeResult, run_episode
from selfstab_ros.learning.mlp_policy import MlpPolicy
from selfstab_ros.resources import models_dir  # re-exported: the commands' default folder

FloatArray = NDArray[np.float64]
Policy = Callable[[FloatArray], int]

FULL_LAMBDAS = (0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 1.0)
FULL_NUS = (1, 2, 5, 10, 25, 100)
QUICK_LAMBDAS = (0.02, 0.2, 1.0)
QUICK_NUS = (1, 10)
WEIGHTINGS = ('x', 'all')
BOOTSTRAP = 2000


@dataclass(frozen=True)
class Variant:
    """A sweep variant: nominal policy, recovery strategy, metric weighting."""

    policy: str
    strategy: str
    weights: str

    @property
    def label(self) -> str:
        """Short name, e.g. ``dqn/greedy/x``."""
        return f'{self.policy}/{self.strategy}/{self.weights}'


@dataclass(frozen=True)
class CellStats:
    """One sweep cell's aggregate over its episodes (paired with the baseline's same seeds)."""

    policy: str
    strategy: str
    weights: str
    lam: float
    nu: int
    episodes: int
    mean: float
    std: float
    ci_low: float
    ci_high: float
    diff: float
    diff_ci_low: float
    diff_ci_high: float
    relative: float
    nudges: float
    stops: float
    landed: float
    crash: float
    timeout: float
    steps: float
    excursions: float
    recovered: float
    recovery_time: float


def bootstrap_ci(values: FloatArray, rng: np.random.Generator,
                 n: int = BOOTSTRAP) -> tuple[float, float]:
    """Return the 95% percentile-bootstrap interval of the mean of ``values``."""
    idx = rng.integers(0, len(values), (n, len(values)))
    means = values[idx].mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def metric_for(weights: str, model: SafetyModel) -> Metric:
    """Return the Manhattan metric of a weighting: ``x`` only, or ``all`` standardised by Psi.

    Raises:
        ConfigError: for an unknown weighting.

    """
    if weights == 'x':
        return Metric(1.0, tuple(1.0 if i == 0 else 0.0 for i in range(len(STATE_NAMES))))
    if weights == 'all':
        states = model.visited.states
        spread = np.std(states, axis=0) if len(states) > 1 else np.ones(len(STATE_NAMES))
        return Metric(1.0, tuple(float(1.0 / max(s, 1e-3)) for s in spread))
    raise ConfigError(f'unknown weighting {weights!r}; choose one of {list(WEIGHTINGS)}')


def safe_region(lam: float, legitimate: Region) -> Box:
    """Return Z for threshold lambda: ``-lambda <= x <= lambda``, other attributes as in L.

    Raises:
        ConfigError: when L is not a Box, or lambda is not positive.

    """
    if not isinstance(legitimate, Box):
        raise ConfigError(f'the lander sweep needs L as a Box, got {type(legitimate).__name__}')
    if not lam > 0:
        raise ConfigError(f'lambda must be > 0, got {lam!r}')
    low = list(legitimate.low)
    high = list(legitimate.high)
    low[0], high[0] = max(low[0], -lam), min(high[0], lam)
    return Box(tuple(low), tuple(high))


def summarize_cell(variant: Variant, lam: float, nu: int, results: list[EpisodeResult],
                   baseline: FloatArray, rng: np.random.Generator) -> CellStats:
    """Aggregate a cell's episodes; the difference to RL-only is paired by seed."""
    scores = np.asarray([r.score for r in results])
    diff = scores - baseline
    lo, hi = bootstrap_ci(scores, rng)
    dlo, dhi = bootstrap_ci(diff, rng)
    base = float(np.mean(baseline))
    n = len(results)
    exc = sum(r.excursions for r in results)
    rec = sum(r.recovered for r in results)
    return CellStats(
        variant.policy, variant.strategy, variant.weights, lam, nu, n, float(np.mean(scores)),
        float(np.std(scores)), lo, hi, float(np.mean(diff)), dlo, dhi,
        float(np.mean(diff) / abs(base)) if base else math.nan,
        sum(r.nudges for r in results) / n, sum(r.stops for r in results) / n,
        sum(r.outcome == 'landed' for r in results) / n,
        sum(r.outcome == 'crash' for r in results) / n,
        sum(r.outcome == 'timeout' for r in results) / n,
        sum(r.steps for r in results) / n, exc / n, rec / exc if exc else math.nan,
        sum(r.recovery_steps for r in results) / rec if rec else math.nan)


def run_cells(env: Any, policy: Policy, model: SafetyModel, variant: Variant,
              lambdas: Sequence[float], nus: Sequence[int], seeds: Sequence[int],
              baseline: FloatArray, rng: np.random.Generator, progress: Any,
              episode_rows: list[dict[str, Any]]) -> list[CellStats]:
    """Play every (lambda, nu) cell of one variant over ``seeds``."""
    metric = metric_for(variant.weights, model)
    out: list[CellStats] = []
    for lam in lambdas:
        cell_model = model.with_regions(safe=safe_region(lam, model.legitimate), metric=metric)
        for nu in nus:
            stab = Stabilizer(cell_model, StabilizerConfig(strategy=variant.strategy,
                                                           nudge_period=nu))
            results = []
            for seed in seeds:
                r = run_episode(env, policy, seed, stabilizer=stab)
                results.append(r)
                episode_rows.append({'variant': variant.label, 'lambda': lam, 'nu': nu,
                                     **asdict(r)})
                progress.update(1)
            out.append(summarize_cell(variant, lam, nu, results, baseline, rng))
    return out


def gust_trial(env: Any, policy: Policy, model: SafetyModel, variant: Variant, lam: float,
               nus: Sequence[int], seeds: Sequence[int], gust: Gust, rng: np.random.Generator,
               progress: Any) -> list[dict[str, Any]]:
    """Compare RL-only and RL+SS (one row per nu) under gusts: same seeds, same gust draws.

    Excursions (Z fails) and their recovery are counted for RL-only too, with the same Z.
    """
    metric = metric_for(variant.weights, model)
    cell_model = model.with_regions(safe=safe_region(lam, model.legitimate), metric=metric)
    rows = []
    plain: FloatArray | None = None
    for nu in (0, *nus):
        stab = None if nu == 0 else Stabilizer(cell_model, StabilizerConfig(
            strategy=variant.strategy, nudge_period=nu))
        results = []
        for seed in seeds:
            results.append(run_episode(env, policy, seed, stabilizer=stab, safety=cell_model,
                                       gust=gust, gust_seed=seed + 7919))
            progress.update(1)
        scores = np.asarray([r.score for r in results])
        if plain is None:
            plain = scores
        lo, hi = bootstrap_ci(scores - plain, rng) if nu else (0.0, 0.0)
        exc = sum(r.excursions for r in results)
        rec = sum(r.recovered for r in results)
        rows.append({
            'variant': variant.label, 'lambda': lam, 'nu': nu,
            'mode': 'RL+SS' if nu else 'RL only', 'episodes': len(results),
            'mean': float(scores.mean()), 'std': float(scores.std()),
            'min': float(scores.min()), 'max': float(scores.max()),
            'diff': float(np.mean(scores - plain)), 'diff_ci_low': lo, 'diff_ci_high': hi,
            'gusts_per_episode': sum(r.gusts for r in results) / len(results),
            'excursions': exc, 'recovered': rec,
            'recovery_rate': rec / exc if exc else math.nan,
            'mean_recovery_steps': sum(r.recovery_steps for r in results) / rec if rec
            else math.nan,
            'landed': sum(r.outcome == 'landed' for r in results) / len(results),
            'crash': sum(r.outcome == 'crash' for r in results) / len(results),
            'nudges_per_episode': sum(r.nudges for r in results) / len(results),
        })
    return rows


# --- output ----------------------------------------------------------------------------------

def _fmt(x: float, digits: int = 1) -> str:
    return 'n/a' if isinstance(x, float) and math.isnan(x) else f'{x:.{digits}f}'


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write dict rows (keys of the first row as the header)."""
    if not rows:
        return
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        writer = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if not k.startswith('_')],
                                extrasaction='ignore')
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f'{v:.4f}' if isinstance(v, float) else v)
                             for k, v in row.items() if not k.startswith('_')})


def markdown_table(cells: list[CellStats], baselines: dict[str, dict[str, float]],
                   lambdas: Sequence[float], nus: Sequence[int]) -> str:
    """Return per variant a lambda x nu table of mean score (relative change vs RL-only)."""
    parts: list[str] = []
    variants = sorted({(c.policy, c.strategy, c.weights) for c in cells})
    for pol, strat, w in variants:
        b = baselines[pol]
        parts.append(f'**{pol} / {strat} / weights {w}** (RL-only {b["mean"]:.1f}, '
                     f'95% CI {b["ci_low"]:.1f}..{b["ci_high"]:.1f})\n')
        parts.append('| lambda \\ nu | ' + ' | '.join(str(n) for n in nus) + ' |')
        parts.append('|---' * (len(nus) + 1) + '|')
        lookup = {(c.lam, c.nu): c for c in cells
                  if (c.policy, c.strategy, c.weights) == (pol, strat, w)}
        for lam in lambdas:
            row = []
            for nu in nus:
                c = lookup[(lam, nu)]
                sig = '*' if c.diff_ci_low > 0 or c.diff_ci_high < 0 else ''
                row.append(f'{c.mean:.1f} ({100 * c.relative:+.1f}%){sig}')
            parts.append(f'| {lam:g} | ' + ' | '.join(row) + ' |')
        parts.append('')
    parts.append('`*`: the paired 95% bootstrap CI of the difference to RL-only excludes 0.')
    return '\n'.join(parts)


def plot_fig2(path: Path, cells: list[CellStats], baseline: dict[str, float], policy: str,
              nus: Sequence[int]) -> None:
    """Write a Fig.-2-style plot: mean score vs lambda per nu, one column per variant.

    The top row shows the whole range; the bottom row zooms in around RL-only, where the
    paper's effect (+5%) would show.
    """
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    mine = [c for c in cells if c.policy == policy]
    panels = sorted({(c.strategy, c.weights) for c in mine})
    fig, axes = plt.subplots(2, len(panels), figsize=(3.6 * len(panels), 5.6), dpi=72,
                             sharey='row', squeeze=False)
    colors = plt.get_cmap('viridis')(np.linspace(0, 0.9, len(nus)))
    base = baseline['mean']
    for col, (strat, w) in enumerate(panels):
        for row in (0, 1):
            ax = axes[row][col]
            ax.axhspan(baseline['ci_low'], baseline['ci_high'], color='grey', alpha=0.25)
            ax.axhline(base, color='black', lw=1, label='RL only (95% CI)')
            for color, nu in zip(colors, nus):
                cs = sorted((c for c in mine if (c.strategy, c.weights, c.nu) == (strat, w, nu)),
                            key=lambda c: c.lam)
                lam = np.asarray([c.lam for c in cs])
                mean = np.asarray([c.mean for c in cs])
                err = np.asarray([[c.mean - c.ci_low for c in cs],
                                  [c.ci_high - c.mean for c in cs]])
                ax.errorbar(lam, mean, yerr=err, color=color, marker='o', ms=3, capsize=2,
                            lw=1, label=f'nu = {nu}')
            ax.set_xscale('log')
            if row == 0:
                ax.set_title(f'{policy}: {strat}, weights {w}', fontsize=9)
            else:
                ax.set_ylim(base - 0.25 * abs(base), base + 0.12 * abs(base))
                ax.axhline(1.05 * base, color='tab:red', lw=0.8, ls='--',
                           label='RL only + 5% (paper)')
                ax.set_xlabel('safety threshold lambda')
    axes[0][0].set_ylabel('mean score (95% CI)')
    axes[1][0].set_ylabel('zoom around RL only')
    axes[1][-1].legend(fontsize=6, loc='lower right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_heatmap(path: Path, cells: list[CellStats], policy: str, lambdas: Sequence[float],
                 nus: Sequence[int]) -> None:
    """Write heatmaps of the relative change vs RL-only (%), one panel per variant."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    mine = [c for c in cells if c.policy == policy]
    panels = sorted({(c.strategy, c.weights) for c in mine})
    fig, axes = plt.subplots(1, len(panels), figsize=(3.8 * len(panels), 3.4), dpi=80,
                             squeeze=False)
    for ax, (strat, w) in zip(axes[0], panels):
        grid = np.full((len(lambdas), len(nus)), np.nan)
        for c in mine:
            if (c.strategy, c.weights) == (strat, w):
                grid[list(lambdas).index(c.lam), list(nus).index(c.nu)] = 100 * c.relative
        # +-10% saturates the colours: the interesting cells are the moderate ones.
        im = ax.imshow(grid, cmap='RdBu', vmin=-10, vmax=10, aspect='auto')
        for i in range(len(lambdas)):
            for j in range(len(nus)):
                ax.text(j, i, f'{grid[i, j]:.0f}', ha='center', va='center', fontsize=7)
        ax.set_xticks(range(len(nus)), [str(n) for n in nus])
        ax.set_yticks(range(len(lambdas)), [f'{x:g}' for x in lambdas])
        ax.set_xlabel('nudge period nu')
        ax.set_ylabel('lambda')
        ax.set_title(f'{policy}: {strat}, {w} (% vs RL only)', fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# --- command line ----------------------------------------------------------------------------

def load_cells(path: Path) -> tuple[list[CellStats], dict[str, dict[str, float]]]:
    """Read the cells and RL-only baselines back from a ``lander_sweep.csv``."""
    cells: list[CellStats] = []
    baselines: dict[str, dict[str, float]] = {}
    names = [f.name for f in dataclasses.fields(CellStats)]
    with open(path, newline='', encoding='utf-8') as fh:
        for row in csv.DictReader(fh):
            if row['strategy'] == 'rl-only':
                baselines[row['policy']] = {k: float(row[k]) for k in
                                            ('mean', 'std', 'ci_low', 'ci_high', 'episodes')}
                continue
            values: dict[str, Any] = {}
            for name in names:
                raw = row[name]
                values[name] = raw if name in ('policy', 'strategy', 'weights') else (
                    int(raw) if name in ('nu', 'episodes') else float(raw))
            cells.append(CellStats(**values))
    return cells, baselines


def replot(out: Path) -> None:
    """Redraw the figures of ``out`` from its ``lander_sweep.csv``."""
    cells, baselines = load_cells(out / 'lander_sweep.csv')
    lambdas = sorted({c.lam for c in cells})
    nus = sorted({c.nu for c in cells})
    for p in sorted(baselines):
        plot_fig2(out / f'lander_fig2_{p}.png', cells, baselines[p], p, nus)
        plot_heatmap(out / f'lander_heatmap_{p}.png', cells, p, lambdas, nus)


def load_policies(env: Any, env_kind: str, names: Sequence[str],
                  policy_file: Path | None) -> dict[str, Policy]:
    """Return the nominal policies by name (``dqn`` from its .npz, or ``heuristic``)."""
    out: dict[str, Policy] = {}
    for name in names:
        if name == 'dqn':
            out[name] = MlpPolicy.load(policy_file or models_dir() / f'lander_{env_kind}_dqn.npz')
        elif name == 'heuristic':
            out[name] = heuristic_policy(env)
        else:
            raise ConfigError(f'unknown policy {name!r}; choose dqn or heuristic')
    return out


@dataclass(frozen=True)
class Options:
    """One sweep and gust comparison: env, seeds, output folder, variants, grid and gusts.

    Every (policy, strategy, weights) variant runs every (lambda, nu) cell on episodes ``seed``
    .. ``seed + episodes - 1``. The gust comparison runs at ``gust_lambda`` over ``gust_nus``
    (None: ``nus``) with ``gust_variant`` ('STRATEGY/WEIGHTS'; None: the best variant at
    ``gust_lambda`` in the sweep); ``gusts=False`` skips it, ``gusts_only`` skips the sweep.
    """

    env: str = 'gym'
    seed: int = 20000
    out: Path = Path('out/lander')
    episodes: int = 100
    policies: tuple[str, ...] = ('dqn', 'heuristic')
    strategies: tuple[str, ...] = ('greedy', 'lookahead')
    weights: tuple[str, ...] = WEIGHTINGS
    lambdas: tuple[float, ...] = FULL_LAMBDAS
    nus: tuple[int, ...] = FULL_NUS
    policy_file: Path | None = None
    safety_file: Path | None = None
    gust_probability: float = 0.01
    gust_low: float = 0.2
    gust_high: float = 0.5
    gust_lambda: float = 0.2
    gust_nus: tuple[int, ...] | None = None
    gust_variant: str | None = None
    gusts: bool = True
    gusts_only: bool = False
    progress: bool = True


def run(options: Options) -> str:
    """Run the sweep and the gust comparison, write the files to ``out``; return the report.

    Raises ``ConfigError`` for an unknown weighting or policy, or ``gusts_only`` without a
    ``gust_variant``; ``OSError`` when a model cannot be read or ``out`` written.
    """
    from selfstab_ros.extras import tqdm

    t0 = time.perf_counter()
    lambdas, nus, episodes = options.lambdas, options.nus, options.episodes
    policy_names, strategies, weightings = options.policies, options.strategies, options.weights
    for w in weightings:
        if w not in WEIGHTINGS:
            raise ConfigError(f'unknown weighting {w!r}; choose from {list(WEIGHTINGS)}')
    env = make_env(options.env)
    policies = load_policies(env, options.env, policy_names, options.policy_file)
    model = SafetyModel.load(options.safety_file
                             or models_dir() / f'lander_{options.env}_safety.npz')
    model = model.with_regions(legitimate=legitimate_region(env))
    seeds = [options.seed + i for i in range(episodes)]
    variants = [Variant(p, s, w) for p in policy_names for s in strategies for w in weightings]
    gust = Gust(probability=options.gust_probability, low=options.gust_low,
                high=options.gust_high)
    if options.gusts_only and not options.gust_variant:
        raise ConfigError('--gusts-only needs --gust-variant STRATEGY/WEIGHTS')
    gust_nus = options.gust_nus if options.gust_nus is not None else nus
    n_cells = 0 if options.gusts_only else len(variants) * len(lambdas) * len(nus)
    n_gust = 1 + len(gust_nus) if options.gusts else 0
    n_total = episodes * len(policy_names) * (1 + n_cells // len(policy_names) + n_gust)
    progress = tqdm(total=n_total, disable=not options.progress, unit='ep', mininterval=5.0,
                    desc='lander sweep', file=sys.stderr)
    rng = np.random.default_rng(options.seed)
    baselines: dict[str, dict[str, float]] = {}
    base_scores: dict[str, FloatArray] = {}
    episode_rows: list[dict[str, Any]] = []
    for name, policy in policies.items():
        results = []
        for seed in seeds:
            results.append(run_episode(env, policy, seed))
            progress.update(1)
        scores = np.asarray([r.score for r in results])
        episode_rows += [{'variant': f'{name}/rl-only', 'lambda': math.inf, 'nu': 0, **asdict(r)}
                         for r in results]
        lo, hi = bootstrap_ci(scores, rng)
        base_scores[name] = scores
        baselines[name] = {'mean': float(scores.mean()), 'std': float(scores.std()),
                           'ci_low': lo, 'ci_high': hi, 'episodes': len(scores),
                           'landed': sum(r.outcome == 'landed' for r in results) / len(results),
                           'crash': sum(r.outcome == 'crash' for r in results) / len(results)}
    cells: list[CellStats] = []
    for v in ([] if options.gusts_only else variants):
        cells += run_cells(env, policies[v.policy], model, v, lambdas, nus, seeds,
                           base_scores[v.policy], rng, progress, episode_rows)
    sweep_seconds = time.perf_counter() - t0
    best: dict[str, CellStats] = {}
    for v in variants:
        mine = [c for c in cells if (c.policy, c.strategy, c.weights) ==
                (v.policy, v.strategy, v.weights)]
        if mine:
            best[v.label] = max(mine, key=lambda c: c.mean)
    gust_rows: list[dict[str, Any]] = []
    for name, policy in policies.items() if options.gusts else ():
        # Gusts at the moderate threshold --gust-lambda, with --gust-variant, or else the
        # variant that scored best there in the sweep (the best cell overall is often
        # lambda >= 1, where Z never fails).
        if options.gust_variant:
            strategy, _, weights = options.gust_variant.partition('/')
            if weights not in WEIGHTINGS:
                raise ConfigError(f'--gust-variant {options.gust_variant!r}: expected e.g. '
                                  "'lookahead/all'")
        else:
            mine = [c for c in cells if c.policy == name]
            at = [c for c in mine if c.lam == options.gust_lambda] or mine
            top = max(at, key=lambda c: c.mean)
            strategy, weights = top.strategy, top.weights
        gust_rows += gust_trial(env, policy, model, Variant(name, strategy, weights),
                                options.gust_lambda, gust_nus, seeds, gust, rng, progress)
    progress.close()
    total_seconds = time.perf_counter() - t0
    return _write_outputs(options, cells, baselines, best, gust_rows, episode_rows,
                          sweep_seconds, total_seconds, gust)


def _write_outputs(options: Options, cells: list[CellStats],
                   baselines: dict[str, dict[str, float]], best: dict[str, CellStats],
                   gust_rows: list[dict[str, Any]], episode_rows: list[dict[str, Any]],
                   sweep_seconds: float, total_seconds: float, gust: Gust) -> str:
    lambdas, nus, episodes = options.lambdas, options.nus, options.episodes
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    rows = [{'policy': p, 'strategy': 'rl-only', 'weights': '', 'lam': math.inf, 'nu': 0,
             'episodes': b['episodes'], 'mean': b['mean'], 'std': b['std'],
             'ci_low': b['ci_low'], 'ci_high': b['ci_high']} for p, b in baselines.items()]
    write_csv(out / 'lander_sweep.csv', [asdict(c) for c in cells] + [
        {**r, 'diff': 0.0, 'diff_ci_low': 0.0, 'diff_ci_high': 0.0, 'relative': 0.0}
        for r in rows])
    write_csv(out / 'lander_episodes.csv', episode_rows)
    write_csv(out / 'lander_gusts.csv', gust_rows)
    for p in options.policies if cells else ():
        plot_fig2(out / f'lander_fig2_{p}.png', cells, baselines[p], p, nus)
        plot_heatmap(out / f'lander_heatmap_{p}.png', cells, p, lambdas, nus)
    lines = [f'# Lander sweep ({options.env}, {episodes} episodes per cell, seeds '
             f'{options.seed}..{options.seed + episodes - 1})', '',
             markdown_table(cells, baselines, lambdas, nus) if cells else '(sweep skipped)',
             '', '## Best cell per variant', '',
             '| variant | lambda | nu | mean | vs RL only | paired 95% CI of difference |',
             '|---|---|---|---|---|---|']
    for label, c in best.items():
        lines.append(f'| {label} | {c.lam:g} | {c.nu} | {c.mean:.1f} | '
                     f'{100 * c.relative:+.1f}% | {c.diff_ci_low:+.1f}..{c.diff_ci_high:+.1f} |')
    lines += ['', f'## Gusts (probability {gust.probability} per step, |kick| '
              f'U({gust.low}, {gust.high}) in vx)', '',
              '| variant | lambda | nu | mode | mean | nudges/episode | excursions | recovered '
              '| mean recovery steps | landed | crash | difference (paired 95% CI) |',
              '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for g in gust_rows:
        lines.append(
            f'| {g["variant"]} | {g["lambda"]:g} | {g["nu"]} | {g["mode"]} | {g["mean"]:.1f} | '
            f'{g["nudges_per_episode"]:.1f} | {g["excursions"]} | '
            f'{_fmt(100 * g["recovery_rate"])}% | '
            f'{_fmt(g["mean_recovery_steps"])} | {100 * g["landed"]:.0f}% | '
            f'{100 * g["crash"]:.0f}% | {g["diff"]:+.1f} ({g["diff_ci_low"]:+.1f}..'
            f'{g["diff_ci_high"]:+.1f}) |')
    lines += ['', f'Sweep run time {sweep_seconds:.0f} s, total {total_seconds:.0f} s.', '']
    (out / 'lander_sweep.md').write_text('\n'.join(lines), encoding='utf-8')
    summary = {
        'env': options.env, 'episodes_per_cell': episodes, 'first_seed': options.seed,
        'lambdas': list(lambdas), 'nus': list(nus), 'baselines': baselines,
        'best': {k: asdict(v) for k, v in best.items()},
        'gusts': [{k: v for k, v in g.items() if not k.startswith('_')} for g in gust_rows],
        'sweep_seconds': round(sweep_seconds, 1), 'total_seconds': round(total_seconds, 1),
    }
    (out / 'lander_summary.json').write_text(
        json.dumps(summary, indent=2, allow_nan=True) + '\n', encoding='utf-8')
    return '\n'.join(lines)
