"""The oracle on the real Gymnasium LunarLander: exact replays, proofs that replay, the CLI."""
import csv

import numpy as np
import pytest

from selfstab_ros.cli import experiment_lander_oracle
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.experiments import lander_eval as le
from selfstab_ros.experiments import lander_oracle as lo
from selfstab_ros.learning.lander_envs import heuristic_policy, make_env

pytest.importorskip('Box2D')

SEED = 30000
SCENARIO = le.SCENARIOS['shoves']


@pytest.fixture(scope='module')
def gym():
    env = make_env('gym')
    model = le.lander_model(env, 'gym', 0.2)
    policy = heuristic_policy(env)
    yield env, model, policy
    env.close()


def _episode(env, model, policy, seed=SEED):
    log = lo.ActionLog(env)
    row = le.play(log, policy, None, SCENARIO, seed, model)
    return log, row


def test_a_replayed_prefix_reaches_the_recorded_state_and_a_wrong_one_is_caught(gym):
    env, model, policy = gym
    log, _ = _episode(env, model, policy)
    t = min(60, len(log.actions) - 1)
    a = lo.attempt(env, model, SCENARIO, SEED, log.actions[:t], lo.open_loop(log.actions[t:]),
                   horizon=len(log.actions) - t, lam=0.2, expect=log.states[t])
    assert a.steps >= 1
    with pytest.raises(RuntimeError, match='not deterministic'):
        lo.attempt(env, model, SCENARIO, SEED, log.actions[:t], lo.open_loop([]), 1, 0.2,
                   expect=log.states[t] + 1e-3)


def test_a_found_sequence_replays_to_z_in_a_fresh_env(gym):
    env, model, policy = gym
    policies = {'heuristic': policy}
    for seed in range(SEED, SEED + 10):
        log, row = _episode(env, model, policy, seed)
        back = [e for e in row['excursion_log'] if e.recovered]
        if back:
            break
    else:
        pytest.fail('no excursion came back in 10 heuristic episodes')
    e = back[0]
    v = lo.search(env, model, SCENARIO, seed, log.actions, log.states, e.start, policies,
                  lo.QUICK_BUDGET, 0.2)
    assert v.found and v.by and len(v.actions) == v.steps
    # the proof, checked independently: replay from reset in a new env, Z holds at its end
    fresh = make_env('gym')
    kicks = le.Perturber(SCENARIO, seed + 7919)
    obs, _ = fresh.reset(seed=seed)
    for a in [*log.actions[:e.start], *v.actions]:
        kicks.maybe_apply(fresh)
        obs, *_ = fresh.step(a)
    fresh.close()
    assert abs(float(obs[0])) <= 0.2 and model.is_legitimate(np.asarray(obs, dtype=np.float64))


def test_an_excursion_at_the_last_state_is_not_searched(gym):
    env, model, policy = gym
    log, _ = _episode(env, model, policy)
    v = lo.search(env, model, SCENARIO, SEED, log.actions, log.states, len(log.actions),
                  {'heuristic': policy}, lo.QUICK_BUDGET, 0.2)
    assert (v.found, v.rollouts) == (False, 0)


def test_a_hopeless_start_uses_the_whole_budget_and_reports_how_close_it_came(gym):
    env, model, policy = gym
    log, _ = _episode(env, model, policy, SEED + 1)  # the heuristic crashes far out here
    # two steps before the episode's end there is no time to fly anywhere
    t = len(log.actions) - 2
    x = abs(float(log.states[t][0]))
    if x <= 0.5:
        pytest.skip('the heuristic landed near the pad: not a hopeless start')
    v = lo.search(env, model, SCENARIO, SEED + 1, log.actions, log.states, t,
                  {'heuristic': policy},
                  lo.QUICK_BUDGET, 0.2)
    assert not v.found and v.rollouts == lo.QUICK_BUDGET.rollouts and v.closest > 0


def test_budget_is_validated():
    with pytest.raises(ConfigError):
        lo.OracleBudget(rollouts=0)
    with pytest.raises(ConfigError):
        lo.OracleBudget(population=2, elite=3)


def test_cli_quick_writes_the_tables_and_figure(tmp_path, capsys):
    code = experiment_lander_oracle.main(['--quick', '--policies', 'heuristic', '--strategies',
                                          'rl-only', '--out', str(tmp_path), '--no-progress'])
    assert code == 0
    text = capsys.readouterr().out
    assert 'back inside of recoverable' in text
    with open(tmp_path / 'lander_oracle.csv', encoding='utf-8') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1 and rows[0]['strategy'] == 'rl-only'
    r = rows[0]
    assert int(r['recoverable']) == int(r['back_inside']) + int(r['found'])
    assert int(r['searched']) == int(r['judged']) - int(r['back_inside'])
    assert (tmp_path / 'lander_oracle.png').stat().st_size > 0


def test_cli_rejects_an_unknown_strategy(tmp_path, capsys):
    assert experiment_lander_oracle.main(['--quick', '--strategies', 'nope', '--out',
                                          str(tmp_path), '--no-progress']) == 2
    assert 'unknown strategy' in capsys.readouterr().err
