"""The one resource lookup: explicit path, environment, checkout, ament share, in that order."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from selfstab_ros import resources
from selfstab_ros.resources import ENV, ResourceNotFoundError, find

ROOT = Path(__file__).resolve().parents[2]


def fake_prefix(tmp_path: Path, name: str, relative: str) -> Path:
    """An ament prefix with the package marker and one data file under its share."""
    prefix = tmp_path / name
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'selfstab_ros'
    marker.parent.mkdir(parents=True)
    marker.write_text('')
    data = prefix / 'share' / 'selfstab_ros' / relative
    data.parent.mkdir(parents=True, exist_ok=True)
    data.write_text(name)
    return prefix


def test_the_checkout_is_found_and_holds_the_shipped_layouts(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', '')
    assert resources.checkout_root() == ROOT
    assert find('config/maze_open.txt') == ROOT / 'config' / 'maze_open.txt'


def test_the_environment_comes_before_the_checkout_and_the_explicit_path_before_all(
        tmp_path, monkeypatch):
    data = tmp_path / 'data' / 'config' / 'maze_open.txt'
    data.parent.mkdir(parents=True)
    data.write_text('mine')
    monkeypatch.setenv(ENV, str(tmp_path / 'data'))
    assert find('config/maze_open.txt') == data
    other = tmp_path / 'given.txt'
    other.write_text('given')
    assert find('config/maze_open.txt', other) == other
    with pytest.raises(ResourceNotFoundError, match=r'cannot find .*missing\.txt'):
        find('config/maze_open.txt', tmp_path / 'missing.txt')  # given: the only candidate


def test_the_ament_share_needs_the_index_marker(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    monkeypatch.setattr(resources, 'checkout_root', lambda: None)  # as if installed
    indexed = fake_prefix(tmp_path, 'indexed', 'config/only_here.yaml')
    unindexed = tmp_path / 'unindexed' / 'share' / 'selfstab_ros' / 'config' / 'x.yaml'
    unindexed.parent.mkdir(parents=True)
    unindexed.write_text('')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path / "unindexed"}:{indexed}')
    assert find('config/only_here.yaml').read_text() == 'indexed'
    with pytest.raises(ResourceNotFoundError) as err:
        find('config/x.yaml')
    text = str(err.value)
    assert str(indexed / 'share' / 'selfstab_ros' / 'config' / 'x.yaml') in text
    assert str(unindexed) not in text and ENV in text and '\n' not in text


def test_a_users_relative_path_is_tried_from_the_working_directory_first(tmp_path,
                                                                        monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'config').mkdir()
    (tmp_path / 'config' / 'maze_open.txt').write_text('cwd')
    assert find('config/maze_open.txt', cwd=True) == Path('config/maze_open.txt')
    assert find('config/maze_open.txt') == ROOT / 'config' / 'maze_open.txt'


def test_the_lookup_imports_no_ros():
    code = ('import sys, selfstab_ros.resources, selfstab_ros.ros.params; '
            'sys.exit(int("rclpy" in sys.modules or "ament_index_python" in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code], cwd=ROOT, timeout=60).returncode == 0


#: Imported first by the hidden-checkout run (``sitecustomize`` on PYTHONPATH): drops every
#: sys.path entry holding a source tree's selfstab_ros but the copy (as test_packaging's guard).
HIDE_CHECKOUT = """import os, sys
keep = os.environ['SELFSTAB_COPY']
sys.path[:] = [p for p in sys.path if p == keep or not os.path.isfile(
    os.path.join(p or os.getcwd(), 'selfstab_ros', '__init__.py'))]
"""

#: Modules that once called ``resources.find`` at import time.
LAZY_MODULES = ('selfstab_ros.experiments.lander', 'selfstab_ros.experiments.lander_eval',
                'selfstab_ros.experiments.maze', 'selfstab_ros.experiments.pushes',
                'selfstab_ros.learning.train_maze', 'selfstab_ros.learning.lander_transitions',
                'sim_bridge.demo')


def without_data(tmp_path: Path) -> tuple[dict[str, str], Path]:
    """An environment whose selfstab_ros is a copy of the code alone: no checkout, no share.

    The copy holds ``selfstab_ros/`` and ``sim_bridge/`` but no ``package.xml`` and no
    ``config/``; ``SELFSTAB_DATA`` is an empty folder. Returns the environment and that folder.
    """
    import os
    import shutil
    copy = tmp_path / 'code'
    for package in ('selfstab_ros', 'sim_bridge'):
        shutil.copytree(ROOT / package, copy / package,
                        ignore=shutil.ignore_patterns('__pycache__'))
    guard = tmp_path / 'guard'
    guard.mkdir()
    (guard / 'sitecustomize.py').write_text(HIDE_CHECKOUT)
    empty = tmp_path / 'empty'
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH')}
    env.update(PYTHONPATH=f'{guard}{os.pathsep}{copy}', SELFSTAB_COPY=str(copy),
               SELFSTAB_DATA=str(empty), AMENT_PREFIX_PATH='')
    return env, empty


def test_importing_needs_no_data_and_the_command_says_where_it_looked(tmp_path):
    env, empty = without_data(tmp_path)
    probe = ('import importlib, sys; from selfstab_ros import resources; '
             f'[importlib.import_module(m) for m in {LAZY_MODULES!r}]; '
             'print(resources.checkout_root()); print(sys.modules["selfstab_ros"].__file__)')
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            env=env, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    checkout, where = result.stdout.split('\n')[:2]
    assert checkout == 'None' and where.startswith(str(tmp_path / 'code')), result.stdout
    # The lookup happens when the data is used: the command fails with one line naming the
    # places it looked, and the exit code of a bad value.
    cases = [(['train', 'maze', '--layout', 'open'], 'config/maze_training.yaml'),
             (['train', 'lander-transitions', '--envs', 'gym'], 'config/models')]
    for args, relative in cases:
        run = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', *args],
                             capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
        lines = run.stderr.strip().splitlines()
        assert run.returncode == 2 and len(lines) == 1, (args, run.stderr)
        assert f'cannot find {relative}: looked in {empty / relative}' in lines[0], lines
        assert 'SELFSTAB_DATA' in lines[0] and 'Traceback' not in run.stderr
