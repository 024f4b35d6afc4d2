import csv
import random

import numpy as np
import pytest

from selfstab_ros.cli.experiment_maze import main
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.experiments.maze import (
    SCENARIOS,
    ExperimentConfig,
    load_artifacts,
    run,
    run_scenario,
    self_stabilize,
)
from selfstab_ros.learning.train_maze import default_out
from selfstab_ros.worlds.maze import MazeParams, bfs_distances, load_layout

EPISODES = 400


@pytest.fixture(scope='module')
def results():
    out = run(ExperimentConfig(episodes=EPISODES, seed=1))
    return {(r.layout, r.scenario): r.stats() for r in out}, out


def test_every_scenario_ran_on_both_layouts(results):
    stats, out = results
    assert set(stats) == {(lay, s) for lay in ('open', 'walls') for s in SCENARIOS}
    assert all(len(r.episodes) == EPISODES for r in out)
    for layout in ('open', 'walls'):
        calm = stats[layout, 'no_perturbations']
        assert calm['perturbations'] == 0 and calm['outcomes']['goal'] == EPISODES
        assert calm['min'] > 950
        assert stats[layout, 'rl_only']['ring_perturbations'] > 30


def test_open_layout_rl_ss_recovers_every_time_in_exactly_extent_steps(results):
    stats, _ = results
    for scenario in ('rl_ss_greedy', 'rl_ss_field'):
        s = stats['open', scenario]
        assert s['self_stabilized_pct'] == 100.0
        assert s['fresh_self_stabilized'] > 30
        assert s['slope'] == pytest.approx(1.0, abs=0.05)
    greedy = stats['open', 'rl_ss_greedy']
    assert greedy['time_equals_extent_pct'] == 100.0 and greedy['slope'] == pytest.approx(1.0)
    rl_only = stats['open', 'rl_only']
    assert rl_only['self_stabilized_pct'] < 80 and rl_only['recovery_pct'] < 80
    assert rl_only['mean'] < greedy['mean'] - 50


def test_walls_field_recovers_all_recoverable_and_greedy_stalls(results):
    stats, _ = results
    field, greedy = stats['walls', 'rl_ss_field'], stats['walls', 'rl_ss_greedy']
    assert field['self_stabilized_of_recoverable_pct'] == 100.0
    assert greedy['self_stabilized_of_recoverable_pct'] < 80.0
    assert field['self_stabilized_of_recoverable_pct'] > greedy[
        'self_stabilized_of_recoverable_pct']
    assert field['recovery_pct'] > greedy['recovery_pct']
    assert field['mean_recovery_time'] >= field['mean_bfs_optimum']
    assert field['blocked_edges_learned'] > 0


def test_self_stabilize_counterfactual_distinguishes_greedy_from_field():
    layout = load_layout('walls')
    qtable, model = load_artifacts(default_out(), 'walls')
    params = MazeParams()
    # (5, 8): the wall below it blocks the greedy move S towards (6, 8); the field goes round.
    assert layout.blocked((5, 8), 1)
    greedy = Stabilizer(model, StabilizerConfig(strategy='greedy'))
    field = Stabilizer(model, StabilizerConfig(strategy='field'))
    rng = random.Random(0)
    assert self_stabilize(layout, params, greedy, qtable.action, (5, 8), 0, rng) == (
        'timeout', None)
    outcome, steps = self_stabilize(layout, params, field, qtable.action, (5, 8), 0, rng)
    assert outcome == 'recovered' and steps >= 3
    # The copy learned, the original did not.
    assert field.strategy.blocked_edges == 0


def test_same_seed_same_results_and_the_seed_matters():
    layout = load_layout('open')
    qtable, model = load_artifacts(default_out(), 'open')
    cfg = ExperimentConfig(episodes=60, seed=3)
    scores = [[e.score for e in run_scenario(layout, qtable, model, 'rl_only', c).episodes]
              for c in (cfg, cfg, ExperimentConfig(episodes=60, seed=4))]
    assert scores[0] == scores[1] != scores[2]


def test_command_writes_csv_table_and_figures(tmp_path, capsys, png_size, table):
    out = tmp_path / 'maze'
    assert main(['--episodes', '40', '--layout', 'walls', '--out', str(out), '--seed', '2']) == 0
    printed = capsys.readouterr().out
    assert '## Layout `walls`' in printed and 'RL + SS field (ours)' in printed
    with open(out / 'episodes.csv', newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 40 * len(SCENARIOS)
    assert {r['scenario'] for r in rows} == set(SCENARIOS)
    with open(out / 'perturbations.csv', newline='') as fh:
        pert = list(csv.DictReader(fh))
    # A push into the ring is a legitimate one that leaves Z; off the grid is the illegitimate.
    assert pert and all(p['in_ring'] == str(int(p['legitimate'] == '1' and int(p['extent']) > 0))
                        for p in pert)
    # The printed table is the CSVs' arithmetic: the scores (Fig. 1a's data) from episodes.csv,
    # the counts and the recovery times (Fig. 1b's data) from perturbations.csv.
    cells = table(printed, '## Layout `walls`')
    assert cells[0][1:] == [SCENARIOS[s] for s in SCENARIOS]
    got = {r[0]: dict(zip(SCENARIOS, r[1:])) for r in cells[1:]}
    for scenario in SCENARIOS:
        scores = np.array([float(r['score']) for r in rows if r['scenario'] == scenario])
        assert got['max'][scenario] == f'{scores.max():.0f}'
        assert got['min'][scenario] == f'{scores.min():.0f}'
        assert got['mean'][scenario] == f'{scores.mean():.1f}'
        assert got['std'][scenario] == f'{scores.std():.1f}'
        if scenario == 'no_perturbations':
            continue
        mine = [p for p in pert if p['scenario'] == scenario]
        ring = [p for p in mine if p['in_ring'] == '1']
        assert got['perturbations into the ring'][scenario] == str(len(ring))
        assert got['perturbations off the grid'][scenario] == str(
            sum(p['legitimate'] == '0' for p in mine))
        fresh = [p for p in ring if p['self_stabilized'] == 'recovered' and p['from_safe'] == '1']
        assert got['pushed from Z and self-stabilized (rows below)'][scenario] == str(len(fresh))
        assert fresh, scenario
        times = [float(p['stabilization_time']) for p in fresh]
        assert got['mean recovery time'][scenario] == f'{np.mean(times):.2f}'
    assert table((out / 'results.md').read_text(), '## Layout `walls`') == cells
    # The figures: Fig. 1a and Fig. 1b at their size (6.4 x 3.6 and 6.4 x 3.8 in at 90 dpi).
    assert png_size(out / 'maze_walls_scores.png') == (576, 324)
    assert png_size(out / 'maze_walls_recovery.png') == (576, 342)
    assert 'paper RL only' not in (out / 'results.md').read_text()
    assert main(['--episodes', '5', '--layout', 'open', '--out', str(out),
                 '--models', str(tmp_path / 'none')]) == 2


def test_open_table_sits_beside_the_papers_table_3(tmp_path, capsys):
    assert main(['--episodes', '30', '--layout', 'open', '--out', str(tmp_path),
                 '--no-figures']) == 0
    table = (tmp_path / 'results.md').read_text()
    assert '| paper RL + SS | paper RL only | paper no pert. |' in table
    mean_row = next(line for line in table.splitlines() if line.startswith('| mean |'))
    assert mean_row.endswith('| 946 | -80 | 973 |')
    assert np.all(np.isfinite([float(x) for x in mean_row.split('|')[2:6]]))


@pytest.mark.parametrize('name', ['open', 'walls'])
def test_from_every_ring_cell_field_recovers_and_greedy_only_without_walls(name):
    layout = load_layout(name)
    qtable, model = load_artifacts(default_out(), name)
    params, bfs = MazeParams(), bfs_distances(layout)
    ring = [c for c in layout.cells if not layout.is_safe(c)]
    outcomes = {}
    for strategy in ('greedy', 'field'):
        stabilizer = Stabilizer(model, StabilizerConfig(strategy=strategy))
        outcomes[strategy] = [self_stabilize(layout, params, stabilizer, qtable.action, cell, 0,
                                             random.Random(0)) for cell in ring]
    field_times = [steps for outcome, steps in outcomes['field']]
    assert all(outcome == 'recovered' for outcome, _ in outcomes['field'])
    assert all(steps >= bfs[cell] for steps, cell in zip(field_times, ring))
    greedy_ok = [outcome == 'recovered' for outcome, _ in outcomes['greedy']]
    if name == 'open':
        assert all(greedy_ok)
        assert field_times == [layout.distance_to_safety(c) for c in ring]
        assert [s for _, s in outcomes['greedy']] == field_times
    else:
        assert 0 < sum(greedy_ok) < 0.8 * len(ring)
