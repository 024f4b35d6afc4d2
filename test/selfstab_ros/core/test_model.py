import json
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfstab_ros.core import (
    MANHATTAN,
    Box,
    ConfigError,
    GridStateChanges,
    InvalidInputError,
    Metric,
    ModelFormatError,
    SafetyModel,
    SignStateChanges,
)
from selfstab_ros.worlds import maze

MOVES = np.array(maze.MOVES, dtype=float)


def grid_model() -> SafetyModel:
    model = maze.maze_safety_model()
    rng = np.random.default_rng(0)
    for _ in range(500):
        s = rng.integers(6, 16, size=2).astype(float)
        a = int(rng.integers(4))
        model.observe(s, a, np.clip(s + MOVES[a], 6, 15))
    model.metadata['seed'] = 0
    return model


def assert_same(a: SafetyModel, b: SafetyModel) -> None:
    assert a.header() == b.header()
    assert a.omega == b.omega
    np.testing.assert_array_equal(a.visited.states, b.visited.states)


def test_observe_counts_and_keeps_only_safe_states():
    model = grid_model()
    assert int(model.omega.transitions.sum()) == 500
    assert np.all(model.safe.contains_many(model.visited.states))
    model.observe([5, 10], 'S', [6, 10])  # from the unsafe ring into safety
    assert not np.any(np.all(model.visited.states == [5, 10], axis=1))
    assert model.distance_to_safety([2, 12]) == 4.0
    assert model.is_legitimate([20, 20]) and not model.is_legitimate([21, 20])


def test_save_load_round_trip(tmp_path):
    model = grid_model()
    path = model.save(tmp_path / 'm.npz')
    assert_same(model, SafetyModel.load(path))


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(1, 4), st.integers(0, 60), st.floats(0, 1), st.integers(0, 2**31))
def test_round_trip_property(tmp_path, dim, n, band, seed):
    rng = np.random.default_rng(seed)
    names = [f'a{i}' for i in range(dim)]
    model = SafetyModel.empty(['p', 'q', 'r'], Box.from_bounds([-10] * dim, [10] * dim),
                              Box.from_bounds([-1] * dim, [1] * dim),
                              Metric.named('euclidean', rng.uniform(0, 2, dim)),
                              SignStateChanges.for_attributes(names, band), state_names=names)
    for _ in range(n):
        s = rng.uniform(-2, 2, dim)
        model.observe(s, int(rng.integers(3)), s + rng.normal(size=dim))
    path = model.save(tmp_path / f'm{seed}.npz')
    assert_same(model, SafetyModel.load(path))


def test_missing_corrupt_truncated_and_wrong_files(tmp_path):
    path = grid_model().save(tmp_path / 'm.npz')
    with pytest.raises(ModelFormatError, match='does not exist'):
        SafetyModel.load(tmp_path / 'nope.npz')
    data = path.read_bytes()
    (tmp_path / 'trunc.npz').write_bytes(data[:len(data) // 2])
    with pytest.raises(ModelFormatError, match='corrupt or truncated'):
        SafetyModel.load(tmp_path / 'trunc.npz')
    (tmp_path / 'junk.npz').write_bytes(b'\x00' * 100)
    with pytest.raises(ModelFormatError):
        SafetyModel.load(tmp_path / 'junk.npz')
    np.savez(tmp_path / 'other.npz', x=np.arange(3))
    with pytest.raises(ModelFormatError, match='lacks arrays'):
        SafetyModel.load(tmp_path / 'other.npz')


def rewrite_header(path, tmp_path, change):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(arrays['header'].tobytes())
    change(header)
    arrays['header'] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    out = tmp_path / 'edited.npz'
    np.savez(out, **arrays)
    return out


def test_wrong_version_and_inconsistent_header(tmp_path):
    path = grid_model().save(tmp_path / 'm.npz')
    with pytest.raises(ModelFormatError, match='format version 99'):
        SafetyModel.load(rewrite_header(path, tmp_path, lambda h: h.update(version=99)))
    with pytest.raises(ModelFormatError, match='not a selfstab-model'):
        SafetyModel.load(rewrite_header(path, tmp_path, lambda h: h.update(format='x')))
    with pytest.raises(ModelFormatError, match='do not match'):
        SafetyModel.load(rewrite_header(path, tmp_path,
                                        lambda h: h.update(actions=['N', 'S', 'E'])))
    with pytest.raises(ModelFormatError, match='inconsistent'):
        SafetyModel.load(rewrite_header(path, tmp_path,
                                        lambda h: h.update(metric={'name': 'cosine'})))


def test_pickled_object_arrays_are_refused(tmp_path):
    path = tmp_path / 'evil.npz'
    with zipfile.ZipFile(path, 'w') as zf:
        with zf.open('header.npy', 'w') as fh:
            np.save(fh, np.array([{'a': 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ModelFormatError):
        SafetyModel.load(path)


def test_bad_input_and_config():
    model = grid_model()
    with pytest.raises(InvalidInputError):
        model.observe([1, 2], 'X', [1, 3])
    with pytest.raises(InvalidInputError):
        model.distance_to_safety([np.nan, 1])
    with pytest.raises(ConfigError, match='dimensions disagree'):
        SafetyModel.empty('NSEW', Box.from_bounds((1,), (20,)), Box.from_bounds((6, 6), (9, 9)),
                          MANHATTAN, GridStateChanges.unit_moves(2))


def write_v1(model, path):
    """Write ``model`` as this package wrote format version 1 (no transitions, no spec)."""
    header = model.header()
    header.update(version=1, visited_deduplicate=model.visited.deduplicate)
    for key in ('visited', 'transitions', 'spec'):
        header.pop(key)
    np.savez_compressed(path, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
                        omega_counts=model.omega.counts,
                        omega_transitions=model.omega.transitions,
                        omega_delta_sum=model.omega.delta_sum, visited=model.visited.states)
    return path


def continuous_model(**kwargs):
    names = ('x', 'v')
    return SafetyModel.empty(['push', 'pull'], Box.from_bounds((-5, -5), (5, 5)),
                             Box.from_bounds((-1, -1), (1, 1)), Metric.named('euclidean'),
                             SignStateChanges.for_attributes(names, 0.01), state_names=names,
                             **kwargs)


def stream(seed, n):
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, 2)
    out = []
    for _ in range(n):
        a = int(rng.integers(2))
        s2 = np.clip(s + rng.normal((0.05 if a else -0.05, 0.0), 0.02), -1.2, 1.2)
        out.append((s, a, s2))
        s = s2
    return out


def test_format_2_round_trips_transitions_spec_and_psi_parameters(tmp_path):
    spec = {'robot': 'cart', 'attributes': [{'name': 'x', 'low': -5}], 'version': 1}
    model = continuous_model(visited_cell_size=(0.1, 0.2), visited_capacity=50,
                             visited_seed=3, transition_capacity=40, transition_seed=7,
                             spec=spec)
    for s, a, s2 in stream(0, 200):
        model.observe(s, a, s2)
    assert len(model.transitions) == 40 and model.transitions.seen == 200
    loaded = SafetyModel.load(model.save(tmp_path / 'm.npz'))
    assert loaded.header() == model.header() and loaded.spec == spec
    assert loaded.header()['version'] == 2
    np.testing.assert_array_equal(loaded.transitions.states, model.transitions.states)
    np.testing.assert_array_equal(loaded.transitions.actions, model.transitions.actions)
    np.testing.assert_array_equal(loaded.visited.states, model.visited.states)
    assert loaded.visited.cell_size == (0.1, 0.2) and loaded.visited.capacity == 50


def test_version_1_files_still_load_with_an_empty_store(tmp_path):
    model = grid_model()
    loaded = SafetyModel.load(write_v1(model, tmp_path / 'v1.npz'))
    assert loaded.omega == model.omega and len(loaded.transitions) == 0
    assert loaded.spec is None and loaded.visited.deduplicate
    np.testing.assert_array_equal(loaded.visited.states, model.visited.states)
    loaded.observe([6, 6], 'S', [7, 6])  # and it learns on, into the store
    assert len(loaded.transitions) == 1


def test_psi_gets_each_state_of_a_stream_once():
    model = continuous_model()
    trajectory = stream(1, 100)
    for s, a, s2 in trajectory:
        model.observe(s, a, s2)
    states = [trajectory[0][0]] + [s2 for _, _, s2 in trajectory]
    expected = np.array([x for x in states if np.all(np.abs(x) <= 1)])
    np.testing.assert_array_equal(model.visited.states, expected)
    idle = continuous_model(visited_cell_size=0.05)
    for _ in range(1000):  # an idle robot does not grow Psi
        idle.observe([0.5, 0.5], 0, [0.5, 0.5])
    assert len(idle.visited) == 1 and len(idle.transitions) == 1000


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(0, 40), min_size=1, max_size=4), st.integers(0, 2**16),
       st.sampled_from([None, 0.1]))
def test_merging_partial_models_equals_learning_serially(lengths, seed, cell):
    streams = [stream(seed + i, n) for i, n in enumerate(lengths)]
    serial = continuous_model(visited_cell_size=cell)
    parts = []
    for trajectory in streams:
        part = continuous_model(visited_cell_size=cell)
        for s, a, s2 in trajectory:
            serial.observe(s, a, s2)
            part.observe(s, a, s2)
        parts.append(part)
    merged = parts[0]
    for part in parts[1:]:
        assert merged.merge(part) is merged
    np.testing.assert_array_equal(merged.omega.counts, serial.omega.counts)
    np.testing.assert_array_equal(merged.omega.transitions, serial.omega.transitions)
    np.testing.assert_allclose(merged.omega.delta_sum, serial.omega.delta_sum, atol=1e-12)
    np.testing.assert_array_equal(merged.visited.states, serial.visited.states)
    assert merged.visited.seen == serial.visited.seen
    for name in ('states', 'actions', 'next_states'):
        np.testing.assert_array_equal(getattr(merged.transitions, name),
                                      getattr(serial.transitions, name))
    assert merged.transitions.seen == serial.transitions.seen


def test_merge_refuses_models_of_different_robots():
    model = continuous_model()
    with pytest.raises(ConfigError, match='actions'):
        model.merge(grid_model())
    other = continuous_model()
    with pytest.raises(ConfigError, match='safe region'):
        model.merge(other.with_regions(safe=Box.from_bounds((-2, -2), (2, 2))))
    with pytest.raises(ConfigError, match='metric'):
        model.merge(other.with_regions(metric=Metric.named('manhattan')))
    sigma = SafetyModel.empty(['push', 'pull'], other.legitimate, other.safe, other.metric,
                              SignStateChanges.for_attributes(('x', 'v'), 0.5))
    with pytest.raises(ConfigError, match='Sigma'):
        model.merge(sigma)
    a, b = continuous_model(spec={'robot': 'a'}), continuous_model(spec={'robot': 'b'})
    with pytest.raises(ConfigError, match='spec'):
        a.merge(b)


def test_an_idle_robot_does_not_grow_psi_even_without_cells():
    model = continuous_model()
    for _ in range(500):
        model.observe([0.5, 0.5], 0, [0.5, 0.5])
    assert len(model.visited) == 1
    assert model.visited.capacity == 10**6  # continuous Psi is bounded by default
    assert grid_model().visited.capacity == 0  # grid cells bound it already
