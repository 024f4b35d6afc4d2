import csv

import numpy as np
import pytest

from selfstab_ros.cli import experiment_lander_eval
from selfstab_ros.core.excursions import Excursion
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.experiments import lander_eval as le
from selfstab_ros.learning.lander_rollout import run_episode


class ScriptedLander:
    """A Gymnasium-API stand-in whose x follows a script (the other attribute stays 0)."""

    def __init__(self, xs):
        self.xs = xs
        self.t = 0

    def reset(self, seed=None):
        self.t = 0
        return np.array([self.xs[0], 0.0]), {}

    def step(self, action):
        self.t += 1
        done = self.t == len(self.xs) - 1
        return np.array([self.xs[self.t], 0.0]), 1.0, done, False, {}


class ScriptedKicks:
    """``Gust.maybe_apply`` stand-in: kicks before the given steps (so their states are kicked)."""

    def __init__(self, before):
        self.before, self.t = set(before), 0

    def maybe_apply(self, env, rng):
        self.t += 1
        return 0.3 if self.t in self.before else 0.0


def test_episodes_count_the_cores_excursions_and_kicks_supersede():
    legit = Box((-1.0, -1.0), (1.0, 1.0))
    model = SafetyModel.empty(('noop', 'push'), legit, Box((-0.2, -1.0), (0.2, 1.0)),
                              Metric(1.0), SignStateChanges.for_attributes(('x', 'y')))
    # out 2 steps and back; out, kicked further out mid-excursion (a new one), back; out at the end
    xs = [0.0, 0.3, 0.4, 0.1, 0.0, -0.5, -0.6, -0.7, 0.1, 0.5]
    r = run_episode(ScriptedLander(xs), lambda s: 0, 3, safety=model,
                    gust=ScriptedKicks(before={7}))
    ended = [(e.steps, e.ended) for e in r.excursion_log]
    assert ended == [(2, 'recovered'), (2, 'superseded'), (1, 'recovered'), (1, 'episode_end')]
    assert (r.excursions, r.recovered, r.recovery_steps, r.gusts) == (4, 2, 3, 1)
    row = le.play(ScriptedLander(xs), lambda s: 0, None, le.SCENARIOS['none'], 3, model)
    assert (row['excursions'], row['back_inside'], row['superseded']) == (3, 2, 0)
    assert row['steps_outside'] == [2, 3, 1]


class FakeWorld:
    """Just enough of the PyBullet lander for apply_velocity_kick: records the impulses."""

    mass = 5.0

    def __init__(self):
        self.impulses = []
        self.unwrapped = self
        self.world = self

    def shove(self, impulse):
        self.impulses.append(impulse[0])


def test_perturber_schedule_is_seeded_and_has_the_first_shove():
    sc = le.SCENARIOS['shoves']
    runs = []
    for _ in range(2):
        env, p = FakeWorld(), le.Perturber(sc, 11)
        kicks = [p.maybe_apply(env) for _ in range(300)]
        assert len(env.impulses) == sum(k != 0.0 for k in kicks)
        runs.append(kicks)
    assert runs[0] == runs[1]
    assert abs(runs[0][sc.first_step - 1]) == sc.first_kick
    random = [abs(k) for i, k in enumerate(runs[0]) if k and i != sc.first_step - 1]
    assert random and all(sc.low <= k <= sc.high for k in random)
    assert runs[0] != [le.Perturber(sc, 12).maybe_apply(FakeWorld()) for _ in range(300)]


def test_summary_pairs_by_seed():
    base = [{'score': 10.0, 'outcome': 'landed', 'excursions': 1, 'back_inside': 0,
             'steps_outside': [5], 'nudges': 0, 'kept': 0, 'superseded': 0,
             'excursion_log': (Excursion(3, 5, 'episode_end'),),
             'lost_left': 0, 'lost_crash': 0, 'lost_landed': 1, 'lost_timeout': 0}
            for _ in range(4)]
    better = [dict(r, score=r['score'] + 5.0, back_inside=1, lost_landed=0,
                   excursion_log=(Excursion(3, 5, 'recovered'),)) for r in base]
    rng = np.random.default_rng(0)
    s = le.summarize(better, base, rng)
    assert le.summarize(base, base, rng)['lost_landed'] == 4 and s['lost_landed'] == 0
    assert s['score_diff'] == pytest.approx(5.0)
    assert s['score_diff_ci_low'] == pytest.approx(5.0)
    assert s['back_inside_share'] == 1.0 and s['crash'] == 0.0
    assert le.goals(s, le.summarize(base, base, rng)) == (True, True, True)


def test_unrecovered_excursions_are_classified_by_how_they_ended():
    log = [Excursion(0, 3, 'recovered'), Excursion(5, 2, 'left'), Excursion(9, 1, 'superseded'),
           Excursion(12, 4, 'episode_end')]
    judged = [e for e in log if e.ended != 'superseded']
    assert le.endings(judged, 'landed') == {'left': 1, 'crash': 0, 'landed': 1, 'timeout': 0}
    assert le.endings(judged, 'crash') == {'left': 1, 'crash': 1, 'landed': 0, 'timeout': 0}
    assert le.endings(judged, 'timeout')['timeout'] == 1
    row = {'strategy': 'plan-pm', 'excursions': 4, 'back_inside': 1, 'superseded': 2,
           'lost_left': 1, 'lost_crash': 0, 'lost_landed': 2, 'lost_timeout': 0}
    table = le.endings_markdown([row])
    assert '| plan-pm | 4 | 1 (25%) | 1 (25%) | 0 (0%) | 2 (50%) | 0 (0%) | 2 |' in table


def test_quick_run_writes_table_csv_and_figure(tmp_path, capsys, png_size, table):
    out = tmp_path / 'eval'
    assert experiment_lander_eval.main(['--quick', '--episodes', '2', '--record-episodes', '6',
                                        '--out', str(out), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert '| gym | shoves | heuristic | plan |' in text
    assert '| plan-pm |' in text and 'landed outside' in text  # the endings' table
    rows = list(csv.DictReader(open(out / 'lander_eval.csv', encoding='utf-8')))
    cells = {(r['policy'], r['strategy']) for r in rows}
    assert cells == {(p, s) for p in le.POLICIES for s in le.STRATEGIES}
    assert all(int(r['transitions']) > 0 for r in rows)
    episodes = list(csv.DictReader(open(out / 'lander_eval_episodes.csv', encoding='utf-8')))
    assert len(episodes) == 2 * len(cells)
    # same seeds in every cell: RL-only and each strategy see the same episode seeds
    by_cell = {}
    for r in episodes:
        by_cell.setdefault((r['policy'], r['strategy']), []).append(r)
    assert len({tuple(e['seed'] for e in v) for v in by_cell.values()}) == 1
    # Each cell's row (the figure's bars) is the arithmetic of its episodes, paired by seed with
    # RL-only for the score difference, and the printed table shows the same figures.
    printed = {(r[2], r[3]): r for r in table(text)[1:]}
    assert set(printed) == cells
    for r in rows:
        mine = by_cell[(r['policy'], r['strategy'])]
        base = {e['seed']: float(e['score']) for e in by_cell[(r['policy'], 'rl-only')]}
        excursions = sum(int(e['excursions']) for e in mine)
        back = sum(int(e['back_inside']) for e in mine)
        assert (int(r['excursions']), int(r['back_inside'])) == (excursions, back)
        assert float(r['back_inside_share']) == pytest.approx(back / excursions, abs=1e-4)
        assert float(r['score']) == pytest.approx(
            np.mean([float(e['score']) for e in mine]), abs=1e-3)
        assert float(r['score_diff']) == pytest.approx(
            np.mean([float(e['score']) - base[e['seed']] for e in mine]), abs=1e-3)
        assert printed[(r['policy'], r['strategy'])][4].startswith(f'{back}/{excursions} (')
        assert printed[(r['policy'], r['strategy'])][8] == f"{float(r['score']):.1f}"
    # Two panels over three cell groups (the three policies): 6 x 6.4 in at 80 dpi.
    assert png_size(out / 'lander_eval.png') == (480, 512)


def test_bad_names_are_config_errors(tmp_path, capsys):
    assert experiment_lander_eval.main(['--policies', 'oracle', '--out', str(tmp_path)]) == 2
    assert 'unknown policy' in capsys.readouterr().err


def test_recording_leaves_out_every_kicked_step():
    """A kick inside a recorded transition is a change no action made: it is not recorded."""
    from selfstab_ros.learning.lander_envs import heuristic_policy, make_env
    env = make_env('gym')
    policy = heuristic_policy(env)
    calm = le.record_transitions(env, [policy], le.SCENARIOS['none'], episodes=1, seed=5)
    every = le.Scenario('every step', 0, 0.0, 1.0, 0.05, 0.05)
    kicked = le.record_transitions(env, [policy], every, episodes=1, seed=5)
    assert len(calm) > 50 and calm.seen == len(calm)
    assert len(kicked) == 0


def test_the_planner_options_reach_the_run(tmp_path, capsys):
    import json
    assert experiment_lander_eval.main([
        '--quick', '--episodes', '1', '--record-episodes', '4', '--policies', 'heuristic',
        '--strategies', 'plan-mi', '--plan-progress', '--plan-safety',
        'y:0.3:inf:5', '--out', str(tmp_path), '--no-progress']) == 0
    planner = json.loads((tmp_path / 'lander_eval_config.json').read_text())['planner']
    assert planner['nominal_progress']
    assert len(planner['safety_terms']) == len(le.LANDER_PLANNER.safety_terms) + 1
    assert planner['safety_terms'][-1]['low'] == 0.3
    assert experiment_lander_eval.main(['--plan-safety', 'y:0.3', '--out', str(tmp_path)]) == 2
    assert 'plan.safety entry' in capsys.readouterr().err


def test_the_check_runs_from_each_cells_own_excursions(tmp_path, capsys):
    out = tmp_path / 'eval'
    assert experiment_lander_eval.main([
        '--quick', '--episodes', '3', '--policies', 'heuristic', '--strategies', 'shield',
        '--check', '150', '--out', str(out), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert "``selfstab check`` from each judged excursion's first state" in text
    rows = {r['strategy']: r for r in csv.DictReader(open(out / 'lander_eval.csv',
                                                          encoding='utf-8'))}
    shield = rows['shield']
    assert int(shield['check_starts']) == int(shield['excursions']) > 0
    assert int(shield['check_back']) == int(shield['back_inside'])
    said, agree = int(shield['check_recovered']), int(shield['check_agree'])
    assert 0 <= said <= int(shield['check_starts']) and 0 <= agree <= int(shield['check_starts'])
    assert int(shield['check_optimistic']) <= said
    assert not rows['rl-only'].get('check_starts')  # only the node-built strategies
    assert f'| gym | shoves | heuristic | shield | {shield["check_starts"]} |' in text
    assert experiment_lander_eval.main(['--check', '-1', '--out', str(tmp_path)]) == 2
    assert experiment_lander_eval.main(['--check', '10', '--fault', '--out',
                                        str(tmp_path)]) == 2
    assert '--check is for the table without --fault' in capsys.readouterr().err


def test_the_summary_counts_each_strategys_cells_against_rl_only():
    def row(policy, strategy, diff=0.0, low=0.0, high=0.0, crash=0.1, back=0.5):
        return {'env': 'gym', 'scenario': 'shoves', 'policy': policy, 'strategy': strategy,
                'score_diff': diff, 'score_diff_ci_low': low, 'score_diff_ci_high': high,
                'crash': crash, 'back_inside_share': back}
    rows = [row('dqn', 'rl-only'), row('early', 'rl-only', crash=0.3, back=0.6),
            row('dqn', 'shield', 10.0, 2.0, 20.0, crash=0.1, back=0.96),
            row('early', 'shield', -4.0, -9.0, -1.0, crash=0.4, back=0.5)]
    text = le.summary_markdown(rows)
    assert '| shield | 2 | +3.0 | +10.0 | -4.0 | 1 / 1 | 1 | 1 | 1 |' in text
    assert '| rl-only |' not in text
    twin = [dict(r, policy=r['policy'].replace('dqn', 'heuristic/shipped')) for r in rows]
    assert '| shield | 2 | +3.0 | +10.0 | -4.0 |' in le.summary_markdown(twin)
