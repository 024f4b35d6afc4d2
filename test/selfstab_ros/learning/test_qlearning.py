import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.cli.train_maze import main
from selfstab_ros.core.errors import ConfigError, ModelFormatError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.learning.qlearning import (
    QLearningConfig,
    QTable,
    optimal_fraction,
    train,
)
from selfstab_ros.learning.train_maze import load_config
from selfstab_ros.worlds.maze import load_layout, maze_safety_model

ROOT = Path(__file__).resolve().parents[3]
MODELS = ROOT / 'config' / 'models'
SMALL = QLearningConfig(episodes=400, epsilon_decay_episodes=200, seed=3)


def small_table():
    return QTable(np.array([[6, 6], [6, 7], [7, 6]]),
                  np.array([[0.0, 2.0, 1.0, 0.0], [5.0, 5.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.5]]),
                  metadata={'layout': 'test'})


def test_action_is_the_argmax_with_ties_to_the_lower_index_and_none_without_a_row():
    q = small_table()
    assert [q.action(s) for s in [(6, 6), (6, 7), (7, 6)]] == [1, 0, 3]
    assert q.action(np.array([6.0, 6.0])) == 1
    for missing in [(1, 1), (6.5, 6), (6, 6, 1), 'x', (float('nan'), 6)]:
        assert q.action(missing) is None
    assert q.row((1, 1)) is None and q.row((6, 7)).tolist() == [5.0, 5.0, 0.0, 0.0]


def test_save_load_round_trip(tmp_path):
    q = small_table()
    path = q.save(tmp_path / 'q.npz')
    back = QTable.load(path)
    assert np.array_equal(back.states, q.states) and np.array_equal(back.values, q.values)
    assert back.actions == q.actions and back.metadata == {'layout': 'test'}
    assert not (tmp_path / 'q.npz.tmp').exists()


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(-50, 50), st.integers(-50, 50)), min_size=1,
                max_size=30, unique=True), st.integers(0, 2**31))
def test_round_trip_keeps_every_action(tmp_path_factory, states, seed):
    values = np.random.default_rng(seed).normal(size=(len(states), 4))
    q = QTable(np.array(states), values)
    back = QTable.load(q.save(tmp_path_factory.mktemp('q') / 'q.npz'))
    assert [back.action(s) for s in states] == [int(np.argmax(v)) for v in values]


def write_npz(path, **arrays):
    with open(path, 'wb') as fh:
        np.savez(fh, **arrays)
    return path


def header(**extra):
    h = {'format': 'selfstab-qtable', 'version': 1, 'actions': list('NSEW'), **extra}
    return np.frombuffer(json.dumps(h).encode(), dtype=np.uint8)


def test_corrupt_files_give_clear_errors(tmp_path):
    good = small_table().save(tmp_path / 'good.npz')
    data = good.read_bytes()
    (tmp_path / 'trunc.npz').write_bytes(data[:len(data) // 2])
    (tmp_path / 'junk.npz').write_bytes(b'not a zip at all')
    states, values = np.array([[6, 6]]), np.zeros((1, 4))
    cases = {
        tmp_path / 'absent.npz': 'does not exist',
        tmp_path / 'trunc.npz': 'corrupt or truncated',
        tmp_path / 'junk.npz': 'corrupt or truncated',
        write_npz(tmp_path / 'lacks.npz', header=header(), states=states): 'lacks arrays',
        write_npz(tmp_path / 'other.npz', header=header(format='other'), states=states,
                  values=values): 'is not a selfstab-qtable',
        write_npz(tmp_path / 'v2.npz', header=header(version=2), states=states,
                  values=values): 'version 2',
        write_npz(tmp_path / 'nan.npz', header=header(), states=states,
                  values=np.full((1, 4), np.nan)): 'NaN',
        write_npz(tmp_path / 'shape.npz', header=header(), states=states,
                  values=np.zeros((1, 3))): 'shape',
        write_npz(tmp_path / 'dup.npz', header=header(), states=np.array([[6, 6], [6, 6]]),
                  values=np.zeros((2, 4))): 'repeat',
        write_npz(tmp_path / 'float.npz', header=header(), states=np.array([[6.5, 6.0]]),
                  values=values): 'integer',
        write_npz(tmp_path / 'head.npz', header=np.frombuffer(b'\xff\xfe', dtype=np.uint8),
                  states=states, values=values): 'unreadable header',
        write_npz(tmp_path / 'pickled.npz', header=header(),
                  states=np.array([object()], dtype=object), values=values): 'corrupt',
    }
    for path, message in cases.items():
        with pytest.raises(ModelFormatError, match=message) as info:
            QTable.load(path)
        assert path.name in str(info.value)
    with pytest.raises(ModelFormatError):
        QTable.load(MODELS / 'maze_open_model.npz')


def test_training_is_seeded_and_records_omega_and_psi():
    layout = load_layout('open')
    a, b = train(layout, SMALL), train(layout, SMALL)
    assert np.array_equal(a.qtable.values, b.qtable.values) and a.returns == b.returns
    c = train(layout, QLearningConfig(**{**SMALL.__dict__, 'seed': 4}))
    assert not np.array_equal(a.qtable.values, c.qtable.values)
    omega = a.model.omega
    assert int(omega.transitions.sum()) == a.model.metadata['transitions'] > 0
    # Sigma order (1,0) (-1,0) (0,1) (0,-1) (0,0): N, S, E, W only ever show their own move
    # or no change (the fence of the safe square), as in the paper's Table 1.
    intended = [1, 0, 2, 3]
    for action, j in enumerate(intended):
        others = [k for k in range(4) if k != j]
        assert omega.counts[action, j] > 0 and omega.counts[action, others].sum() == 0
        assert omega.counts[action, 4] > 0
    assert omega.unclassified == 0
    visited = {tuple(int(x) for x in s) for s in a.model.visited.states}
    assert visited == set(layout.safe_cells)
    assert {tuple(s) for s in a.qtable.states.tolist()} == visited


def test_training_walls_routes_around_them_and_trained_policy_is_optimal():
    layout = load_layout('walls')
    result = train(layout, QLearningConfig(episodes=1500, epsilon_decay_episodes=750))
    assert result.optimal_fraction == 1.0
    assert result.model.omega.counts[:, 4].sum() > result.model.omega.counts[:, 4].min() > 0
    # A Q-table of zeros (argmax -> N everywhere) is far from optimal: the check can fail.
    zeros = QTable(result.qtable.states, np.zeros_like(result.qtable.values))
    assert optimal_fraction(layout, zeros) < 0.2


@pytest.mark.parametrize('name', ['open', 'walls'])
def test_shipped_artifacts_load_and_are_optimal(name):
    layout = load_layout(name)
    q = QTable.load(MODELS / f'maze_{name}_qtable.npz')
    model = SafetyModel.load(MODELS / f'maze_{name}_model.npz')
    assert optimal_fraction(layout, q) == 1.0
    assert model.metadata['layout'] == name and len(model.visited) == 100
    assert model.header()['legitimate'] == maze_safety_model(layout).header()['legitimate']
    probs = model.omega.probabilities()
    assert [int(np.argmax(probs[:, j])) for j in (0, 1, 2, 3)] == [1, 0, 2, 3]


def test_training_config_file_and_bad_configs(tmp_path):
    config = load_config(ROOT / 'config' / 'maze_training.yaml')
    assert config == QLearningConfig()
    (tmp_path / 'a.yaml').write_text('episodes: 10\nlearning_rate: 0.1\n')
    with pytest.raises(ConfigError, match='learning_rate'):
        load_config(tmp_path / 'a.yaml')
    (tmp_path / 'b.yaml').write_text('episodes: ten\n')
    with pytest.raises(ConfigError, match='episodes'):
        load_config(tmp_path / 'b.yaml')
    (tmp_path / 'c.yaml').write_text('alpha: 2.0\n')
    with pytest.raises(ConfigError, match='alpha'):
        load_config(tmp_path / 'c.yaml')
    (tmp_path / 'd.yaml').write_text('episodes: [1\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_config(tmp_path / 'd.yaml')
    assert QLearningConfig().epsilon(0) == 1.0 and QLearningConfig().epsilon(10**6) == 0.05


def test_train_maze_command_writes_both_artifacts_and_prints_omega(tmp_path, capsys):
    assert main(['--layout', 'open', '--episodes', '300', '--out', str(tmp_path),
                 '--no-progress']) == 0
    text = capsys.readouterr().out
    assert '| action | (1,0) | (-1,0) | (0,1) | (0,-1) | (0,0) |' in text
    assert QTable.load(tmp_path / 'maze_open_qtable.npz').action((14, 15)) == 1
    assert len(SafetyModel.load(tmp_path / 'maze_open_model.npz').visited) == 100
    assert main(['--layout', 'nope', '--out', str(tmp_path), '--no-progress']) == 2
