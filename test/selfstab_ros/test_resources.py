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
