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

MOVES = np.array([(-1, 0), (1, 0), (0, 1), (0, -1)], dtype=float)


def grid_model() -> SafetyModel:
    model = SafetyModel.empty('NSEW', Box.from_bounds((1, 1), (20, 20)),
                              Box.from_bounds((6, 6), (15, 15)), MANHATTAN,
                              GridStateChanges.unit_moves(2), state_names=('row', 'col'))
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
