"""Model files: any file, however broken or hostile, is a ModelFormatError naming it."""
import errno
import io
import json
import os
import resource
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfstab_ros.cli import main
from selfstab_ros.core import (
    MANHATTAN,
    Box,
    ConfigError,
    GridStateChanges,
    ModelFormatError,
    SafetyModel,
)
from selfstab_ros.worlds import maze

MOVES = np.array(maze.MOVES, dtype=float)


def small_model() -> SafetyModel:
    model = SafetyModel.empty('NSEW', Box.from_bounds((1, 1), (8, 8)),
                              Box.from_bounds((3, 3), (6, 6)), MANHATTAN,
                              GridStateChanges.unit_moves(2), transition_capacity=50)
    rng = np.random.default_rng(0)
    for _ in range(40):
        s = rng.integers(3, 7, size=2).astype(float)
        a = int(rng.integers(4))
        model.observe(s, a, np.clip(s + MOVES[a], 3, 6))
    return model


def members(path):
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def write_zip(path, files, compression=zipfile.ZIP_STORED):
    with zipfile.ZipFile(path, 'w', compression=compression) as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return path


def npy_bytes(array):
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(array), allow_pickle=False)
    return buf.getvalue()


def fake_npy_header(shape, dtype='<f8'):
    """A .npy member that declares ``shape`` but holds no data (a size bomb)."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_2_0(
        buf, {'descr': dtype, 'fortran_order': False, 'shape': shape})
    return buf.getvalue()


def with_header(path, tmp_path, change, name='edited.npz'):
    files = members(path)
    header = json.loads(np.lib.format.read_array(io.BytesIO(files['header.npy'])).tobytes())
    change(header)
    text = json.dumps(header, allow_nan=True).encode()
    files['header.npy'] = npy_bytes(np.frombuffer(text, dtype=np.uint8))
    return write_zip(tmp_path / name, files)


def with_member(path, tmp_path, name, data, out='edited.npz'):
    files = members(path)
    files[name] = data
    return write_zip(tmp_path / out, files)


def expect_format_error(path, match=None):
    with pytest.raises(ModelFormatError, match=match) as info:
        SafetyModel.load(path)
    message = str(info.value)
    assert str(path) in message and '\n' not in message and len(message) < 400
    return message


def test_hostile_headers(tmp_path):
    good = small_model().save(tmp_path / 'good.npz')
    cases = [
        (lambda h: h.update(dim=float('inf')), 'non-finite'),
        (lambda h: h.update(dim=10**15), "'dim'"),
        (lambda h: h.update(dim=1e400), 'non-finite'),
        (lambda h: h.update(dim='2'), "'dim'"),
        (lambda h: h.update(omega_unclassified=float('inf')), 'non-finite'),
        (lambda h: h.update(omega_unclassified=-1), 'omega_unclassified'),
        (lambda h: h['visited'].update(capacity=float('nan')), 'non-finite'),
        (lambda h: h['visited'].update(seen=2**80), 'seen'),
        (lambda h: h['transitions'].update(capacity=3), 'capacity'),
        (lambda h: h['transitions'].update(seed=-5), 'seed'),
        (lambda h: h.update(actions=['N'] * 10**4, changes={
            'type': 'grid', 'changes': [[i, 0] for i in range(2000)]}), 'Omega cells'),
        (lambda h: h.update(actions='NSEW'), "'actions'"),
        (lambda h: h.update(spec=[1, 2]), 'spec'),
        (lambda h: h.update(metadata=3), 'metadata'),
        (lambda h: h.update(metric={'name': 'manhattan', 'weights': 'ab'}), 'inconsistent'),
        (lambda h: h.update(metric={'name': 'manhattan', 'weights': [1, 2, 3]}), 'weights'),
        (lambda h: h.update(legitimate={'type': 'box', 'low': [0], 'high': [1]}), 'disagrees'),
        (lambda h: h.pop('visited'), 'visited'),
        (lambda h: h.pop('changes'), 'inconsistent'),
    ]
    for i, (change, match) in enumerate(cases):
        expect_format_error(with_header(good, tmp_path, change, f'h{i}.npz'), match)
    deep = '[' * 100_000 + ']' * 100_000
    files = members(good)
    files['header.npy'] = npy_bytes(np.frombuffer(deep.encode(), dtype=np.uint8))
    expect_format_error(write_zip(tmp_path / 'deep.npz', files))


def test_size_bombs_are_refused_before_allocating(tmp_path):
    good = small_model().save(tmp_path / 'good.npz')
    for i, (name, data, match) in enumerate([
            ('visited.npy', fake_npy_header((2**40, 2)), 'declares shape'),
            ('omega_counts.npy', fake_npy_header((2**31, 2**31), '<i8'), 'declares shape'),
            ('header.npy', fake_npy_header((2**40,), '|u1'), 'declares shape'),
            ('visited.npy', npy_bytes(np.zeros((3, 5))), r'expected \(n, 2\)'),
            ('omega_counts.npy', npy_bytes(np.zeros((4, 5))), 'kind'),
            ('omega_counts.npy', npy_bytes(np.full((4, 5), -1)), 'negative'),
            ('omega_delta_sum.npy', npy_bytes(np.full((4, 2), np.inf)), 'non-finite'),
            ('omega_transitions.npy', npy_bytes(np.array(['abc'])), 'dtype'),
            ('transition_actions.npy', npy_bytes(np.zeros(1000, dtype=np.int64)), 'capacity'),
            ('visited.npy', npy_bytes(np.zeros((3, 2)))[:-4], 'declares shape'),
            ('visited.npy', npy_bytes(np.zeros((3, 2))) + b'junk', 'declares shape'),
            ('visited.npy', b'\x93NUMPY\x09\x00' + b'x' * 40, 'npy version'),
            ('visited.npy', b'\x93NUMPY\x01\x00' + b'x' * 40, 'corrupt'),
    ]):
        expect_format_error(with_member(good, tmp_path, name, data, f'b{i}.npz'), match)
    # The byte budget bounds what a file may make us allocate in all.
    with pytest.raises(ModelFormatError, match='budget'):
        SafetyModel.load(good, max_bytes=100)


def test_files_that_are_no_model(tmp_path):
    np.save(tmp_path / 'plain.npy', np.arange(4))
    os.replace(tmp_path / 'plain.npy', tmp_path / 'plain.npz')
    expect_format_error(tmp_path / 'plain.npz', 'plain .npy')
    expect_format_error(write_zip(tmp_path / 'nonpy.npz', {'a.txt': b'hello'}),
                        'without .npy members')
    expect_format_error(write_zip(tmp_path / 'empty.npz', {}), 'without .npy members')
    (tmp_path / 'random.npz').write_bytes(np.random.default_rng(0).bytes(5000))
    expect_format_error(tmp_path / 'random.npz')
    (tmp_path / 'empty_file.npz').write_bytes(b'')
    expect_format_error(tmp_path / 'empty_file.npz')
    expect_format_error(tmp_path / 'no_such.npz', 'does not exist')
    (tmp_path / 'adir.npz').mkdir()
    expect_format_error(tmp_path / 'adir.npz', 'not a file')
    data = small_model().save(tmp_path / 'good.npz').read_bytes()
    for cut in (10, len(data) // 3, len(data) - 30, len(data) - 1):
        (tmp_path / 'cut.npz').write_bytes(data[:cut])
        expect_format_error(tmp_path / 'cut.npz')


def test_an_unreadable_file_is_its_os_error(tmp_path):
    path = small_model().save(tmp_path / 'good.npz')
    path.chmod(0)
    try:
        if os.access(path, os.R_OK):  # root: permissions do not apply, the file reads
            assert SafetyModel.load(path).header() == small_model().header()
        else:
            with pytest.raises(PermissionError):
                SafetyModel.load(path)
    finally:
        path.chmod(0o644)


def test_a_file_that_cannot_be_opened_is_its_os_error_for_every_user(tmp_path):
    # No descriptor left (EMFILE) stops root as well as anyone: the OSError is passed on, not
    # disguised as a format error.
    path = small_model().save(tmp_path / 'good.npz')
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    lowest = os.dup(0)
    os.close(lowest)
    resource.setrlimit(resource.RLIMIT_NOFILE, (lowest, hard))
    try:
        with pytest.raises(OSError) as info:
            SafetyModel.load(path)
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
    assert info.value.errno == errno.EMFILE
    assert SafetyModel.load(path).header() == small_model().header()


@pytest.fixture(scope='module')
def stored_model_bytes(tmp_path_factory):
    """A small model saved uncompressed, so byte flips reach headers and data, not only CRCs."""
    tmp = tmp_path_factory.mktemp('fuzz')
    path = small_model().save(tmp / 'good.npz')
    return write_zip(tmp / 'stored.npz', members(path)).read_bytes()


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_fuzzed_model_files_never_crash(tmp_path, stored_model_bytes, data):
    blob = bytearray(stored_model_bytes)
    for _ in range(data.draw(st.integers(1, 6))):
        kind = data.draw(st.sampled_from(['flip', 'cut', 'insert', 'splice']))
        at = data.draw(st.integers(0, max(0, len(blob) - 1)))
        if kind == 'flip' and blob:
            blob[at] = data.draw(st.integers(0, 255))
        elif kind == 'cut':
            del blob[at:at + data.draw(st.integers(1, 64))]
        elif kind == 'insert':
            blob[at:at] = data.draw(st.binary(min_size=1, max_size=16))
        else:
            blob[at:at + 8] = data.draw(st.sampled_from(
                [b'Infinity', b'NaN     ', b'1e999999', b'99999999', b'-1111111', b'[[[[[[[[']))
    path = tmp_path / 'fuzzed.npz'
    path.write_bytes(bytes(blob))
    try:
        model = SafetyModel.load(path)
    except ModelFormatError as exc:
        assert str(path) in str(exc) and '\n' not in str(exc)
    else:
        # What loads is a whole model: it saves and loads back the same.
        again = SafetyModel.load(model.save(tmp_path / 'again.npz'))
        assert again.header() == model.header() and again.dim == model.dim
        assert np.array_equal(again.omega.transitions, model.omega.transitions)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=4),
    max_leaves=12)


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(['dim', 'actions', 'state_names', 'legitimate', 'safe', 'metric',
                        'changes', 'omega_unclassified', 'visited', 'transitions', 'spec',
                        'metadata', 'version']), json_values)
def test_any_header_value_is_a_format_error_or_a_model(tmp_path, key, value):
    good = small_model().save(tmp_path / 'good.npz')
    path = with_header(good, tmp_path, lambda h: h.update({key: value}))
    try:
        SafetyModel.load(path)
    except ModelFormatError as exc:
        assert str(path) in str(exc) and '\n' not in str(exc)


def test_check_prints_one_line_and_exits_2_on_any_broken_file(tmp_path, capsys):
    good = small_model().save(tmp_path / 'good.npz')
    broken = [with_header(good, tmp_path, lambda h: h.update(dim=float('inf')), 'inf.npz'),
              with_member(good, tmp_path, 'visited.npy', fake_npy_header((2**40, 2)),
                          'bomb.npz'),
              write_zip(tmp_path / 'nonpy.npz', {'a.txt': b'x'})]
    np.save(tmp_path / 'plain.npy', np.arange(3))
    broken.append(os.replace(tmp_path / 'plain.npy', tmp_path / 'plain.npz')
                  or tmp_path / 'plain.npz')
    for path in broken:
        assert main(['check', str(path)]) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and str(path) in err, err


def test_save_refuses_paths_that_name_no_file(tmp_path, monkeypatch):
    model = small_model()
    monkeypatch.chdir(tmp_path)
    for bad in ('/', '.', '', '..', 'sub/'):
        with pytest.raises((ConfigError, OSError)) as info:
            model.save(bad)
        assert 'cannot save the model' in str(info.value)
    with pytest.raises(IsADirectoryError, match='directory'):
        model.save(tmp_path)
    with pytest.raises(FileNotFoundError, match='cannot save the model'):
        model.save(tmp_path / 'missing' / 'm.npz')
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):
            with pytest.raises(PermissionError, match='cannot save the model'):
                model.save(locked / 'm.npz')
    finally:
        locked.chmod(0o700)
    assert not [p for p in tmp_path.rglob('*.tmp')]  # no temporary file left behind
    assert SafetyModel.load(model.save('m.npz')).header() == model.header()
