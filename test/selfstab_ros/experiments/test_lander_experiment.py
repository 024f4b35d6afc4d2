import csv
import json
import math

import numpy as np

from selfstab_ros.cli import experiment_lander
from selfstab_ros.core import Box, Metric, Stabilizer, StabilizerConfig
from selfstab_ros.experiments import lander
from selfstab_ros.learning.lander_envs import GYM_HIGH, GYM_LOW


def _rows(path):
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def test_quick_sweep_writes_sane_outputs(tmp_path, png_size):
    out = tmp_path / 'sweep'
    code = experiment_lander.main(['--quick', '--out', str(out), '--no-progress',
                                   '--episodes', '3', '--seed', '500'])
    assert code == 0
    rows = _rows(out / 'lander_sweep.csv')
    cells = [r for r in rows if r['strategy'] != 'rl-only']
    base = {r['policy']: float(r['mean']) for r in rows if r['strategy'] == 'rl-only'}
    assert set(base) == {'dqn', 'heuristic'}
    # 2 policies x 2 strategies x 2 weightings x 3 lambdas x 2 nus
    assert len(cells) == 2 * 2 * 2 * len(lander.QUICK_LAMBDAS) * len(lander.QUICK_NUS)
    for r in cells:
        assert int(r['episodes']) == 3
        assert float(r['ci_low']) <= float(r['mean']) <= float(r['ci_high'])
        assert -1000 < float(r['mean']) < 400
        assert math.isclose(float(r['diff']), float(r['mean']) - base[r['policy']],
                            abs_tol=1e-3)
        if float(r['lam']) >= 1.0:
            # |x| >= 1 ends the episode, so lambda = 1 never triggers: exactly RL-only.
            assert float(r['nudges']) == 0 and float(r['diff']) == 0
    tiny = [r for r in cells if float(r['lam']) == min(lander.QUICK_LAMBDAS)
            and r['nu'] == '1']
    assert tiny and all(float(r['nudges']) > 10 for r in tiny)
    episodes = _rows(out / 'lander_episodes.csv')
    assert len(episodes) == 3 * (2 + len(cells)) and {e['seed'] for e in episodes} == {
        '500', '501', '502'}
    # Four panels (2 strategies x 2 weightings) per figure: Fig. 2 at 3.6 x 5.6 in per panel and
    # 72 dpi, the heatmaps at 3.8 x 3.4 in and 80 dpi (what they show: the replot test below).
    for policy in ('dqn', 'heuristic'):
        assert png_size(out / f'lander_fig2_{policy}.png') == (1036, 403)
        assert png_size(out / f'lander_heatmap_{policy}.png') == (1216, 272)
    summary = json.loads((out / 'lander_summary.json').read_text())
    assert summary['episodes_per_cell'] == 3 and len(summary['best']) == 8
    gusts = _rows(out / 'lander_gusts.csv')
    assert [(g['mode'], g['nu']) for g in gusts] == [
        ('RL only', '0'), ('RL+SS', '1'), ('RL+SS', '10')] * 2
    # same seeds, same gust draws: RL-only and RL+SS see the same gusts until they diverge
    assert all(float(g['gusts_per_episode']) > 0 for g in gusts)
    assert all(float(g['nudges_per_episode']) > 0 for g in gusts if g['mode'] == 'RL+SS')
    assert all(int(g['recovered']) <= int(g['excursions']) for g in gusts)
    assert '| lambda \\ nu |' in (out / 'lander_sweep.md').read_text()


def test_safe_region_bounds_only_x():
    legit = Box(GYM_LOW, GYM_HIGH)
    z = lander.safe_region(0.2, legit)
    assert z.low[0] == -0.2 and z.high[0] == 0.2 and z.low[1:] == legit.low[1:]
    assert lander.safe_region(10.0, legit).low[0] == legit.low[0]


def test_nudges_come_every_nu_steps_on_the_lander_model():
    from selfstab_ros.core import SafetyModel
    from selfstab_ros.learning.lander_envs import make_env
    from selfstab_ros.learning.lander_rollout import run_episode
    from selfstab_ros.learning.mlp_policy import MlpPolicy
    model = SafetyModel.load(lander.models_dir() / 'lander_gym_safety.npz')
    policy = MlpPolicy.load(lander.models_dir() / 'lander_gym_dqn.npz')
    metric = lander.metric_for('x', model)
    assert metric.weights[0] == 1.0 and sum(metric.weights) == 1.0
    cell = model.with_regions(safe=lander.safe_region(0.0001, model.legitimate), metric=metric)
    env = make_env('gym')
    counts = {}
    for nu in (1, 5):
        stab = Stabilizer(cell, StabilizerConfig(strategy='greedy', nudge_period=nu))
        r = run_episode(env, policy, 7, stabilizer=stab)
        counts[nu] = (r.nudges, r.steps)
    # almost always unsafe: a nudge on (about) every nu-th step
    assert counts[1][0] >= 0.9 * counts[1][1]
    assert abs(counts[5][0] - counts[5][1] / 5) <= 0.1 * counts[5][1] / 5 + 2
    # The 'x' weighting measures the distance along x alone; 'all' weighs every attribute.
    a = np.zeros(len(model.state_names))
    b = np.full_like(a, 5.0)
    b[0] = 0.25
    assert metric.distance(a, b) == 0.25
    weighted = lander.metric_for('all', model)
    assert np.isfinite(weighted.weights).all() and min(weighted.weights) > 0
    assert weighted.distance(a, b) > Metric(1.0, weighted.weights[:1] + (0.0,) * (len(a) - 1)
                                            ).distance(a, b) > 0


def test_replot_redraws_the_figures_from_the_csv(tmp_path, png_size):
    out = tmp_path / 'sweep'
    assert experiment_lander.main(['--quick', '--out', str(out), '--no-progress',
                                   '--episodes', '2', '--policies', 'heuristic',
                                   '--strategies', 'greedy', '--weights', 'x',
                                   '--no-gusts']) == 0
    cells, baselines = lander.load_cells(out / 'lander_sweep.csv')
    assert len(cells) == len(lander.QUICK_LAMBDAS) * len(lander.QUICK_NUS)
    assert set(baselines) == {'heuristic'}
    figures = ('lander_fig2_heuristic.png', 'lander_heatmap_heuristic.png')
    drawn = {name: (out / name).read_bytes() for name in figures}
    for name in figures:
        (out / name).unlink()
    assert experiment_lander.main(['--replot', '--out', str(out)]) == 0
    # Redrawn from the CSV alone, pixel for pixel the figures the sweep drew from its results:
    # the CSV holds everything the figures show.
    assert {name: (out / name).read_bytes() for name in figures} == drawn
    assert png_size(out / figures[0]) == (259, 403) and png_size(out / figures[1]) == (304, 272)


def test_bad_arguments_are_reported(tmp_path, capsys):
    assert experiment_lander.main(['--quick', '--out', str(tmp_path), '--weights', 'z']) == 2
    assert 'unknown weighting' in capsys.readouterr().err
    assert experiment_lander.main(['--quick', '--out', str(tmp_path), '--gusts-only']) == 2
    assert '--gust-variant' in capsys.readouterr().err
