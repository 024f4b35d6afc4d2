"""Imports point one way: sim_bridge may use selfstab_ros, selfstab_ros never uses sim_bridge."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# No exception: the PyBullet lander reaches the learning code through Gymnasium's registry
# (sim_bridge.envs registers it; the selfstab command, the composition root, loads that plugin
# by name, see selfstab_ros/cli.py PLUGINS).
ALLOWED: set[tuple[str, str]] = set()


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_selfstab_ros_never_imports_sim_bridge():
    found = set()
    for path in sorted((ROOT / 'selfstab_ros').rglob('*.py')):
        rel = path.relative_to(ROOT).as_posix()
        for name in _imports(path):
            if name == 'sim_bridge' or name.startswith('sim_bridge.'):
                found.add((rel, name))
    assert found <= ALLOWED, sorted(found - ALLOWED)


def test_the_pure_worlds_import_nothing_of_ros_or_pybullet():
    for path in sorted((ROOT / 'selfstab_ros' / 'worlds').glob('*.py')):
        for name in _imports(path):
            top = name.split('.')[0]
            assert top not in ('rclpy', 'pybullet', 'pybullet_data', 'sim_bridge'), (path, name)


def test_the_check_catches_a_forbidden_import(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('def f():\n    from sim_bridge.worlds import pybullet_grid\n')
    assert 'sim_bridge.worlds' in _imports(bad)
