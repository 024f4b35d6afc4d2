"""The one npz + JSON-header format (core/npzfile.py) and the three artifacts that use it."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core.errors import ConfigError, ModelFormatError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.npzfile import NpzReader, read_npz, write_npz
from selfstab_ros.learning.mlp_policy import MlpPolicy
from selfstab_ros.learning.qlearning import QTable

MODELS = Path(__file__).resolve().parents[3] / 'config' / 'models'
SHIPPED = sorted(MODELS.glob('*.npz'))


def raw(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """The file as numpy itself reads it: the JSON header and every other array."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(arrays.pop('header').tobytes().decode('utf-8'))
    return header, arrays


def same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a, b) and a.tobytes() == b.tobytes()


def loaded_arrays(path: Path, fmt: str) -> tuple[object, dict[str, np.ndarray]]:
    """Load with the artifact's own loader; return it and its arrays under the file's names."""
    if fmt == 'selfstab-model':
        m = SafetyModel.load(path)
        out = {'omega_counts': m.omega.counts, 'omega_transitions': m.omega.transitions,
               'omega_delta_sum': m.omega.delta_sum, 'visited': m.visited.states}
        if m.transitions is not None and len(m.transitions):  # format 2: recorded (s, a, s')
            out.update(m.transitions.to_arrays())
        return m, out
    if fmt == 'selfstab-qtable':
        q = QTable.load(path)
        return q, {'states': q.states, 'values': q.values}
    p = MlpPolicy.load(path)
    out = {}
    for i, (w, b) in enumerate(p.layers):
        out[f'w{i}'], out[f'b{i}'] = w, b
    return p, out


def test_every_shipped_file_loads_the_values_numpy_reads(tmp_path):
    assert len(SHIPPED) >= 10, SHIPPED
    formats = set()
    for path in SHIPPED:
        header, arrays = raw(path)
        formats.add(header['format'])
        obj, mine = loaded_arrays(path, header['format'])
        assert set(mine) == set(arrays), path.name
        for name, expected in arrays.items():
            # float32 policy weights are used as float64: the same numbers, exactly.
            got = mine[name].astype(expected.dtype)
            assert np.array_equal(got.astype(np.float64), mine[name].astype(np.float64))
            assert same(got, expected), (path.name, name)
        # Saved again through the one writer and read by numpy: the same arrays, bit for bit.
        again = obj.save(tmp_path / path.name)
        header2, arrays2 = raw(again)
        assert header2['format'] == header['format']
        for name, expected in arrays.items():
            assert same(arrays2[name], expected), (path.name, name)
    assert formats == {'selfstab-model', 'selfstab-qtable', 'selfstab-mlp-policy'}


def _reader_of(fmt: str, *names: str):
    def load(reader: NpzReader) -> tuple[dict, dict[str, np.ndarray]]:
        header = reader.header(fmt, (1,))
        return header, {n: reader.read(n) for n in names}
    return load


def test_round_trip_is_atomic_and_arrays_are_writable(tmp_path):
    arrays = {'a': np.arange(6, dtype=np.int32).reshape(2, 3),
              'b': np.asfortranarray(np.linspace(0, 1, 12).reshape(3, 4))}
    path = write_npz(tmp_path / 'x.npz', {'format': 'demo', 'version': 1, 'k': [1, 'two']},
                     arrays, what='demo')
    assert [p.name for p in tmp_path.iterdir()] == ['x.npz']  # no temporary file left
    header, got = read_npz(path, 'demo', _reader_of('demo', 'a', 'b'))
    assert header == {'format': 'demo', 'version': 1, 'k': [1, 'two']}
    for name, expected in arrays.items():
        assert got[name].dtype == expected.dtype and np.array_equal(got[name], expected)
        got[name][0, 0] = 7  # a writable copy, not a view of the file's bytes


def test_bad_files_are_one_line_format_errors_naming_the_file(tmp_path):
    good = write_npz(tmp_path / 'good.npz', {'format': 'demo', 'version': 1},
                     {'a': np.zeros(4)}, what='demo')
    (tmp_path / 'junk.npz').write_bytes(b'not a zip at all')
    (tmp_path / 'trunc.npz').write_bytes(good.read_bytes()[:60])
    np.save(tmp_path / 'plain.npy', np.zeros(3))
    with zipfile.ZipFile(tmp_path / 'empty.npz', 'w') as zf:
        zf.writestr('readme.txt', 'hello')
    with zipfile.ZipFile(tmp_path / 'obj.npz', 'w') as zf:
        with zf.open('header.npy', 'w') as fh:
            np.save(fh, np.array([{'a': 1}], dtype=object), allow_pickle=True)
    write_npz(tmp_path / 'other.npz', {'format': 'other', 'version': 1}, {}, what='demo')
    write_npz(tmp_path / 'v9.npz', {'format': 'demo', 'version': 9}, {}, what='demo')
    cases = {
        'junk.npz': 'not a zip archive', 'trunc.npz': 'corrupt', 'plain.npy': 'plain .npy',
        'empty.npz': 'without .npy members', 'obj.npz': 'not a plain numeric type',
        'other.npz': 'is not a demo file', 'v9.npz': 'version 9', 'missing.npz': 'does not exist',
    }
    for name, match in cases.items():
        with pytest.raises(ModelFormatError, match=match) as info:
            read_npz(tmp_path / name, 'demo', _reader_of('demo', 'a'))
        message = str(info.value)
        assert name in message and '\n' not in message, message
    with pytest.raises(ModelFormatError, match='lacks arrays'):
        read_npz(good, 'demo', _reader_of('demo', 'a', 'b'))
    with pytest.raises(ModelFormatError, match='budget'):
        read_npz(good, 'demo', _reader_of('demo', 'a'), max_bytes=16)


def test_writer_refuses_what_it_cannot_write_plainly(tmp_path):
    with pytest.raises(ConfigError, match='not plain JSON'):
        write_npz(tmp_path / 'nan.npz', {'x': float('nan')}, {}, what='demo')
    with pytest.raises(ConfigError, match='not a file name'):
        write_npz('', {}, {}, what='demo')
    with pytest.raises(ValueError):  # numpy refuses object arrays without pickle
        write_npz(tmp_path / 'obj.npz', {}, {'a': np.array([object()])}, what='demo')
    assert not list(tmp_path.iterdir())


@settings(max_examples=30, deadline=None)
@given(st.dictionaries(st.text(min_size=1, max_size=8),
                       st.one_of(st.integers(-2**40, 2**40), st.text(max_size=20),
                                 st.booleans(), st.none()), max_size=6),
       st.lists(st.floats(allow_nan=False, width=32), max_size=20))
def test_header_and_array_round_trip(tmp_path_factory, extra, values):
    """Property: whatever plain JSON header and float vector go in come out equal."""
    path = tmp_path_factory.mktemp('rt') / 'x.npz'
    header = {**extra, 'format': 'demo', 'version': 1}
    write_npz(path, header, {'a': np.asarray(values, dtype=np.float32)}, what='demo')
    got_header, got = read_npz(path, 'demo', _reader_of('demo', 'a'))
    assert got_header == header
    assert same(got['a'], np.asarray(values, dtype=np.float32))
