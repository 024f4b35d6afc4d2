import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sim_bridge.envs  # noqa: F401 -- registers the PyBullet lander with Gymnasium
from selfstab_ros.core import InvalidInputError, ModelFormatError, SafetyModel
from selfstab_ros.learning.dqn import init_layers
from selfstab_ros.learning.lander_envs import make_env
from selfstab_ros.learning.lander_rollout import evaluate
from selfstab_ros.learning.mlp_policy import MlpPolicy

MODELS = Path(__file__).resolve().parents[3] / 'config' / 'models'


def _policy(seed=0):
    return MlpPolicy(init_layers((8, 16, 16, 4), np.random.default_rng(seed)),
                     actions=('noop', 'left', 'main', 'right'), metadata={'note': 'test'})


def test_save_load_round_trip(tmp_path):
    policy = _policy()
    path = policy.save(tmp_path / 'p.npz')
    loaded = MlpPolicy.load(path)
    states = np.random.default_rng(1).normal(size=(50, 8))
    assert loaded.actions == policy.actions and loaded.metadata == {'note': 'test'}
    assert np.allclose(loaded.q_values_many(states), policy.q_values_many(states), atol=1e-5)
    assert [loaded.action(s) for s in states] == [policy.action(s) for s in states]
    with np.load(path, allow_pickle=False) as data:  # no object arrays anywhere
        assert all(data[k].dtype != object for k in data.files)


def test_action_rejects_malformed_states():
    policy = _policy()
    for bad in ([0.0] * 7, [np.nan] + [0.0] * 7, 'abc'):
        with pytest.raises(InvalidInputError):
            policy.action(bad)


def _rewrite(src, dst, change):
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez(dst, **arrays)
    return dst


def _header(arrays):
    return json.loads(arrays['header'].tobytes().decode())


def _set_header(arrays, header):
    arrays['header'] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)


def test_corrupt_files_raise_model_format_errors(tmp_path):
    good = _policy().save(tmp_path / 'good.npz')
    raw = good.read_bytes()
    cases = {}
    cases['missing'] = tmp_path / 'nope.npz'
    (tmp_path / 'truncated.npz').write_bytes(raw[: len(raw) // 2])
    cases['truncated'] = tmp_path / 'truncated.npz'
    (tmp_path / 'garbage.npz').write_bytes(b'not a zip file at all')
    cases['garbage'] = tmp_path / 'garbage.npz'
    cases['no_layer'] = _rewrite(good, tmp_path / 'a.npz', lambda a: a.pop('w1'))
    cases['nan'] = _rewrite(good, tmp_path / 'b.npz', lambda a: a['w0'].__setitem__((0, 0),
                                                                                      np.nan))
    cases['shape'] = _rewrite(good, tmp_path / 'c.npz',
                              lambda a: a.__setitem__('w1', np.zeros((3, 16))))
    cases['format'] = _rewrite(good, tmp_path / 'd.npz', lambda a: _set_header(
        a, {**_header(a), 'format': 'other'}))
    cases['version'] = _rewrite(good, tmp_path / 'e.npz', lambda a: _set_header(
        a, {**_header(a), 'version': 99}))
    cases['header'] = _rewrite(good, tmp_path / 'f.npz', lambda a: a.__setitem__(
        'header', np.frombuffer(b'\xff\xfe{', dtype=np.uint8)))
    cases['no_header'] = _rewrite(good, tmp_path / 'g.npz', lambda a: a.pop('header'))
    cases['layers'] = _rewrite(good, tmp_path / 'h.npz', lambda a: _set_header(
        a, {**_header(a), 'layers': 'three'}))
    cases['dim'] = _rewrite(good, tmp_path / 'i.npz', lambda a: _set_header(
        a, {**_header(a), 'state_dim': 5}))
    for name, path in cases.items():
        with pytest.raises(ModelFormatError) as info:
            MlpPolicy.load(path)
        assert str(path.name) in str(info.value), name
    # an object array inside is refused too (allow_pickle=False), still as a format error
    with zipfile.ZipFile(tmp_path / 'obj.npz', 'w') as zf:
        with zf.open('header.npy', 'w') as fh:
            np.save(fh, np.array([{'a': 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ModelFormatError):
        MlpPolicy.load(tmp_path / 'obj.npz')


def test_shipped_gym_policy_and_model_load_and_land():
    policy = MlpPolicy.load(MODELS / 'lander_gym_dqn.npz')
    model = SafetyModel.load(MODELS / 'lander_gym_safety.npz')
    assert policy.state_dim == 8 and policy.n_actions == 4
    assert model.state_names[0] == 'x' and len(model.visited) > 1000
    assert model.omega.transitions.sum() > 100_000
    scores = evaluate(make_env('gym'), policy, range(10000, 10005))
    assert np.mean(scores) > 100


def test_shipped_bullet_policy_and_model_load_and_land():
    policy = MlpPolicy.load(MODELS / 'lander_bullet_dqn.npz')
    model = SafetyModel.load(MODELS / 'lander_bullet_safety.npz')
    assert policy.metadata['env'] == 'bullet' and len(model.visited) > 1000
    env = make_env('bullet')
    assert np.mean(evaluate(env, policy, range(10000, 10003))) > 100
    env.close()
