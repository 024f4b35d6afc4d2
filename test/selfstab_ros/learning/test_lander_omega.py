import csv
import json

import numpy as np
import pytest

import sim_bridge.envs  # noqa: F401 -- registers the PyBullet lander with Gymnasium
from selfstab_ros.cli import train_lander
from selfstab_ros.core import Box, ConfigError, SafetyModel
from selfstab_ros.learning.lander_envs import (
    STATE_NAMES,
    Gust,
    apply_velocity_kick,
    legitimate_region,
    make_env,
)
from selfstab_ros.learning.lander_safety import LanderRecorder, physics_checks, table2
from selfstab_ros.learning.mlp_policy import MlpPolicy


def _collect(steps=3000, seed=0):
    env = make_env('gym')
    rng = np.random.default_rng(seed)
    rec = LanderRecorder(psi_every=2, psi_max=500, seed=seed)
    state, _ = env.reset(seed=seed)
    for _ in range(steps):
        a = int(rng.integers(4))
        nxt, _, term, trunc, _ = env.step(a)
        rec.add(state, a, nxt)
        state = nxt
        if term or trunc:
            rec.flush()
            state, _ = env.reset()
    rec.flush()
    return env, rec


def test_omega_encodes_the_lander_physics():
    env, rec = _collect()
    checks = physics_checks(rec.omega)
    assert [c.claim for c in checks] == ['left engine decreases vx', 'right engine increases vx',
                                         'main engine increases vy']
    assert all(c.holds for c in checks), checks
    probs = rec.omega.probabilities()
    labels = rec.omega.changes.labels
    # the paper's readings are strong, not marginal: > 0.8 each on random-action data
    assert probs[1, labels.index('-vx')] > 0.8
    assert probs[3, labels.index('+vx')] > 0.8
    assert probs[2, labels.index('+vy')] > 0.8
    # and without an engine gravity wins: noop decreases vy
    assert probs[0, labels.index('-vy')] > 0.8
    assert len(labels) == 2 * 8 + 1


def test_table2_has_the_papers_shape():
    _, rec = _collect(steps=800)
    text = table2(rec.omega)
    lines = text.splitlines()
    assert lines[0] == ('| action | X + | X - | Y + | Y - | V_x + | V_x - | V_y + | V_y - '
                        '| transitions |')
    assert [line.split('|')[1].strip() for line in lines[2:]] == [
        'N (noop)', 'L (left)', 'M (main)', 'R (right)']
    assert len(table2(rec.omega, STATE_NAMES).splitlines()[0].split('|')) == 2 * 8 + 4
    with pytest.raises(ConfigError):
        table2(rec.omega, ('z',))


def test_recorder_builds_a_model_with_a_bounded_psi(tmp_path):
    env, rec = _collect(steps=3000)
    model = rec.model(legitimate_region(env))
    assert 0 < len(model.visited) <= 500
    assert model.omega.transitions.sum() == 3000
    assert np.all(np.asarray(model.changes.step) > 0)
    loaded = SafetyModel.load(model.save(tmp_path / 'm.npz'))
    assert loaded.omega == model.omega and len(loaded.visited) == len(model.visited)


def test_gust_kicks_the_lander_sideways():
    env = make_env('gym')
    state, _ = env.reset(seed=3)
    apply_velocity_kick(env, 0.5)
    kicked, *_ = env.step(0)
    env.reset(seed=3)
    plain, *_ = env.step(0)
    assert kicked[2] - plain[2] == pytest.approx(0.5, abs=0.02)
    assert Gust(0.0).maybe_apply(env, np.random.default_rng(0)) == 0.0
    assert abs(Gust(1.0).maybe_apply(env, np.random.default_rng(0))) >= 0.3
    with pytest.raises(ConfigError):
        Gust(1.5)


def test_legitimate_region_holds_every_observation():
    env = make_env('gym')
    legit = legitimate_region(env)
    assert isinstance(legit, Box)
    high = env.observation_space.high.astype(np.float64)
    assert legit.contains(high) and legit.contains(env.observation_space.low.astype(np.float64))
    assert not legit.contains(np.where(np.isfinite(high), high + 1.0, high))


def test_quick_training_writes_its_artifacts(tmp_path, capsys, png_size):
    assert train_lander.main(['--quick', '--out', str(tmp_path), '--no-progress',
                              '--seed', '3']) == 0
    summary = json.loads((tmp_path / 'lander_gym_summary.json').read_text())
    assert summary['seed'] == 3 and summary['dqn_eval']['n'] == 3
    assert summary['heuristic_eval']['mean'] > 100
    printed = capsys.readouterr().out
    assert 'X +' in printed
    assert (f"DQN mean {summary['dqn_eval']['mean']:.1f} +- {summary['dqn_eval']['std']:.1f} "
            f'over 3 episodes') in printed
    # The saved policy and model load back and are what the summary says was trained.
    policy = MlpPolicy.load(tmp_path / 'lander_gym_dqn.npz')
    assert policy.metadata['seed'] == 3 and policy.metadata['env'] == 'gym'
    model = SafetyModel.load(tmp_path / 'lander_gym_safety.npz')
    assert int(model.omega.transitions.sum()) == summary['omega_transitions'] > 0
    assert len(model.visited) == summary['psi_states'] > 0
    assert f"{summary['omega_transitions']} training transitions" in (
        tmp_path / 'lander_gym_omega.md').read_text()
    # The learning curve's data: one row per training episode, ending where the next begins.
    with open(tmp_path / 'lander_gym_episodes.csv', newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == summary['episodes'] > 0
    ends = [int(r['end_step']) for r in rows]
    assert ends == sorted(ends) and ends[-1] <= summary['total_steps']
    assert sum(int(r['length']) for r in rows) == ends[-1]
    assert png_size(tmp_path / 'lander_gym_curve.png') == (630, 324)  # 7 x 3.6 in at 90 dpi


def test_bad_config_is_reported(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('gym: [1, 2]\n')
    assert train_lander.main(['--config', str(bad), '--out', str(tmp_path)]) == 2
    assert 'no section' in capsys.readouterr().err


def test_omega_on_the_pybullet_lander_encodes_the_same_physics():
    env = make_env('bullet')
    rng = np.random.default_rng(1)
    rec = LanderRecorder(psi_every=2, psi_max=200)
    state, _ = env.reset(seed=1)
    for _ in range(1500):
        a = int(rng.integers(4))
        nxt, _, term, trunc, _ = env.step(a)
        rec.add(state, a, nxt)
        state = nxt
        if term or trunc:
            state, _ = env.reset()
    rec.flush()
    assert all(c.holds for c in physics_checks(rec.omega))
    env.close()


def test_bullet_gust_kicks_the_lander_sideways():
    env = make_env('bullet')
    env.reset(seed=3)
    apply_velocity_kick(env, 0.5)
    kicked, *_ = env.step(0)
    env.reset(seed=3)
    plain, *_ = env.step(0)
    assert kicked[2] - plain[2] == pytest.approx(0.5, abs=0.02)
    env.close()
