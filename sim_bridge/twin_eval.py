"""The deployed lander graph against lander-eval, strategy by strategy, on the twin.

``python -m sim_bridge.twin_eval [--episodes N] [--quick] [--out DIR]`` plays N paired lander
episodes of the demo's deployed setting through :mod:`sim_bridge.twin` (the bridge's impulses
after the step, a 20 N s shove at step 20 and random shoves and gusts at p = 0.02; the
heuristic; the supervisor's YAML with the demo's overrides; the shipped
``lander_bullet_safety.npz`` with its stored transitions), RL-only against ``greedy`` (the
demo's nu 8), ``plan`` and ``plan-mi`` (lander-eval's LANDER_PLANNER as the YAML's commented
block sets it) and ``shield`` (the YAML's). Episode j is a run of its own with bridge seed
``seed + j``, so every strategy meets the same start and the same perturbation draws (paired);
the demo as one run, where the perturbation stream runs on across episodes, is the first line
of the output. Then the same
strategies in lander-eval's own setting (velocity kicks before the step on the
Gymnasium-wrapped PyBullet lander, the shipped model with lander-eval's L and the YAML's
x-only ``metric_weights``, as the node has them), for comparison.

Per cell: share of excursions back inside, crash % (crash or off screen), score and the paired
95% bootstrap CI of its difference to RL-only (lander-eval's ``summarize``). Writes
``twin_eval.csv`` (one row per cell), ``twin_eval_episodes.csv``, ``twin_eval.md`` (the printed
table) and ``twin_eval.png``.
"""
from __future__ import annotations

import csv
import math
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.commandline import Parser, positive
from selfstab_ros.core.excursions import Excursion
from sim_bridge import graph, twin
from sim_bridge.lander_strategies import OVERRIDES

STRATEGIES = ('rl-only', 'greedy', 'plan', 'plan-mi', 'shield')


def episode_row(report: dict[str, Any], counts: dict[str, int], seed: int) -> dict[str, Any]:
    """Return lander-eval's episode row for one bridge episode report (crash: or off screen)."""
    from selfstab_ros.experiments import lander_eval as le

    log = [Excursion.from_dict(x) for x in report['excursions']]
    judged = [e for e in log if e.ended != 'superseded']
    outcome = 'crash' if report['outcome'] in ('crash', 'illegitimate') else report['outcome']
    return {'seed': seed, 'score': float(report['score']), 'steps': int(report['steps']),
            'outcome': outcome, 'bridge_outcome': report['outcome'],
            'nudges': counts['nudges'], 'kept': counts['kept'], 'stops': counts['stops'],
            'kicks': int(report['perturbations']), 'excursions': len(judged),
            'back_inside': sum(e.recovered for e in judged), 'superseded': len(log) - len(judged),
            'steps_outside': [e.steps for e in judged], 'excursion_log': log,
            **{f'lost_{k}': v for k, v in le.endings(judged, outcome).items()}}


def node_setting(strategy: str, model: Path, seed: int) -> twin.GraphSetting:
    """Return the demo's supervised (or, ``rl-only``, disabled) lander graph of one episode."""
    run = graph.Run('lander', 'eval', strategy != 'rl-only', 1)
    return graph.node_parameters(run, seed=seed, layout='open', model=model, strategy=strategy)


def twin_rows(strategy: str, model: Path, seeds: Sequence[int]) -> list[dict[str, Any]]:
    """Play one single-episode twin run per seed; return the episode rows."""
    prepared = twin.supervision(node_setting(strategy, model, seeds[0]))
    rows = []
    for seed in seeds:
        out = twin.run(node_setting(strategy, model, seed), prepared=prepared)
        rows.append(episode_row(out.episodes[0], out.counts[0], seed))
    return rows


def compare_strategies(model: Path, seeds: Sequence[int],
                       strategies: Sequence[str] = STRATEGIES, *, label: str = 'deployed',
                       rng: np.random.Generator | None = None, base: Any = None,
                       episode_rows: list[dict[str, Any]] | None = None, echo: Any = None
                       ) -> list[dict[str, Any]]:
    """Return one summary row per strategy on the twin of the deployed lander graph.

    ``model``: the file the supervisor loads; every strategy plays the same ``seeds``
    (a single-episode run each), paired with RL-only (lander-eval's ``summarize``; ``base``:
    RL-only's rows when already played). ``episode_rows`` receives every episode's row.
    """
    from selfstab_ros.experiments import lander_eval as le

    rng = rng if rng is not None else np.random.default_rng(1)
    base = base if base is not None else twin_rows('rl-only', model, seeds)
    cells = []
    started = time.monotonic()
    for strategy in ('rl-only', *[s for s in strategies if s != 'rl-only']):
        rows = base if strategy == 'rl-only' else twin_rows(strategy, model, seeds)
        cells.append({'env': 'twin', 'scenario': 'bridge', 'policy': f'heuristic/{label}',
                      'strategy': strategy, **le.summarize(rows, base, rng)})
        if episode_rows is not None:
            episode_rows += [{'setting': 'twin', 'model': label, 'strategy': strategy,
                              **_flat(r)} for r in rows]
        if echo is not None:
            echo(f'  twin {label:8} {strategy:8} score {cells[-1]["score"]:7.1f}, '
                 f'crash {100 * cells[-1]["crash"]:4.1f}%  '
                 f'({time.monotonic() - started:.0f} s)')
    return cells


def demo_run(model: Path, episodes: int, seed: int, strategy: str
             ) -> dict[str, tuple[float, int]]:
    """The demo's lander runs as one run each (RL-only, ``strategy``): mean score, crashes."""
    out = {}
    for name in ('rl-only', strategy):
        run = graph.Run('lander', 'demo', name != 'rl-only', episodes)
        result = twin.run(graph.node_parameters(run, seed=seed, layout='open', model=model,
                                               strategy=name))
        out[name] = (statistics.fmean(e['score'] for e in result.episodes),
                     sum(e['outcome'] == 'crash' for e in result.episodes))
    return out


def evaluate(episodes: int, seed: int, echo: Any = print,
             strategies: Sequence[str] = STRATEGIES
             ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run every cell; return the summary rows and the episode rows."""
    import sim_bridge.envs  # noqa: F401 -- registers the PyBullet lander with Gymnasium
    from selfstab_ros.experiments import lander_eval as le

    rng = np.random.default_rng(seed + 1)
    seeds = [seed + 50_000 + j for j in range(episodes)]
    episode_rows: list[dict[str, Any]] = []
    started = time.monotonic()
    cells = compare_strategies(graph.lander_model(), seeds, strategies, label='shipped',
                               rng=rng, episode_rows=episode_rows, echo=echo)
    cfg = le.EvalConfig(lam=graph.lander_lambda(),
                        nu_baseline=OVERRIDES['greedy']['nudge_period'])
    eval_episodes: list[dict[str, Any]] = []
    rows = le.evaluate('bullet', ['shoves'], ['heuristic'],
                       ('rl-only', *[x for x in strategies if x != 'rl-only']), seeds, cfg,
                       record_episodes=0, record_seed=seed + 530_000, model_store=True,
                       episode_rows=eval_episodes)
    for r in rows:
        r['env'], r['policy'] = 'lander-eval', 'heuristic/shipped'
    cells += rows
    episode_rows += [{'setting': 'lander-eval', 'model': 'shipped', **{
        k: v for k, v in r.items() if k not in ('env', 'scenario', 'policy')}}
        for r in eval_episodes]
    echo(f'  lander-eval done ({time.monotonic() - started:.0f} s)')
    return cells, episode_rows


def _flat(row: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in row.items() if k != 'excursion_log'}
    out['steps_outside'] = ' '.join(map(str, row['steps_outside']))
    return out


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write rows (the union of their keys as columns)."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def plot(path: Path, cells: Sequence[dict[str, Any]]) -> None:
    """Score difference to RL-only with its 95% CI, and crash %, per cell."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    cells = [c for c in cells if c['strategy'] != 'rl-only']
    labels = [f'{c["env"]}\n{c["scenario"].replace("-", chr(10), 1)}\n'
              f'{c["policy"].split("/")[1]}\n{c["strategy"]}' for c in cells]
    x = np.arange(len(cells))
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(max(8.0, 0.8 * len(cells)), 7), sharex=True)
    diff = np.array([c['score_diff'] for c in cells])
    low = diff - np.array([c['score_diff_ci_low'] for c in cells])
    high = np.array([c['score_diff_ci_high'] for c in cells]) - diff
    ax1.errorbar(x, diff, yerr=[low, high], fmt='o', capsize=4)
    ax1.axhline(0.0, color='grey', lw=0.8)
    ax1.set_ylabel('score - RL-only (95% CI)')
    ax1.set_title(f'lander: the deployed setting (twin) vs lander-eval, '
                  f'{int(cells[0]["episodes"])} paired episodes per cell')
    ax2.bar(x, [100 * c['crash'] for c in cells])
    ax2.set_ylabel('crash or off screen (%)')
    ax2.set_xticks(x, labels, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def read_cells(path: Path) -> list[dict[str, Any]]:
    """Read ``twin_eval.csv`` back (numbers as floats) for :func:`plot`."""
    def value(text: str) -> Any:
        try:
            return float(text)
        except ValueError:
            return text
    with open(path, encoding='utf-8') as f:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def parser() -> Parser:
    """The options of ``python -m sim_bridge.twin_eval``."""
    p = Parser('python -m sim_bridge.twin_eval', __doc__, paragraphs=1)
    p.add_argument('--episodes', type=positive,
                   help='paired episodes per cell (default: 200; 20 with --quick)')
    p.add_argument('--quick', action='store_true', help='20 paired episodes per cell')
    p.add_argument('--strategies', nargs='+', default=list(STRATEGIES), choices=STRATEGIES,
                   metavar='STRATEGY', help=f'of {", ".join(STRATEGIES)} (RL-only is always '
                   'played: the others are paired with it)')
    p.add_argument('--seed', type=int, default=0, help='first seed of the episodes')
    p.add_argument('--out', type=Path, default=Path('out/twin_eval'),
                   help='folder of the tables and the figure')
    p.add_argument('--replot', action='store_true', help="redraw twin_eval.png from --out's "
                   'twin_eval.csv and stop')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the measurement; print the table; write CSV, Markdown and PNG."""
    args = parser().parse_args(argv)
    if args.replot:
        plot(args.out / 'twin_eval.png', read_cells(args.out / 'twin_eval.csv'))
        return 0
    strategies = tuple(args.strategies)
    episodes = args.episodes if args.episodes is not None else (20 if args.quick else 200)
    args.out.mkdir(parents=True, exist_ok=True)
    from selfstab_ros.experiments import lander_eval as le

    began = time.monotonic()
    one_run = demo_run(graph.lander_model(), 20, args.seed, graph.LANDER_STRATEGY)
    cells, episode_rows = evaluate(episodes, args.seed, strategies=strategies)
    chosen = graph.LANDER_STRATEGY
    header = (f'the demo as one run of 20 episodes (twin): RL-only '
              f'{one_run["rl-only"][0]:.1f} ({one_run["rl-only"][1]} crashes), {chosen} '
              f'{one_run[chosen][0]:.1f} ({one_run[chosen][1]} crashes)\n'
              f'{episodes} paired episodes per cell; twin = the deployed graph in process '
              f'(bridge perturbations), lander-eval = its own kicks; crash = crash or off '
              f'screen; {time.monotonic() - began:.0f} s\n')
    text = header + '\n' + le.markdown(cells)
    write_csv(args.out / 'twin_eval.csv', cells)
    write_csv(args.out / 'twin_eval_episodes.csv', episode_rows)
    (args.out / 'twin_eval.md').write_text(text + '\n', encoding='utf-8')
    plot(args.out / 'twin_eval.png', cells)
    print(text)
    print(f'wrote {args.out}/twin_eval.csv, twin_eval_episodes.csv, twin_eval.md, twin_eval.png')
    return 0 if all(math.isfinite(c['score']) for c in cells) else 1


if __name__ == '__main__':
    sys.exit(main())
