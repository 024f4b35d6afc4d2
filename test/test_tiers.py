"""The test tiers (test/conftest.py, TIERS): every test file in exactly one, every test marked."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

TEST_ROOT = Path(__file__).resolve().parent


@pytest.fixture
def conftest(request):
    """The module test/conftest.py, as pytest loaded it."""
    for plugin in request.config.pluginmanager.get_plugins():
        if Path(getattr(plugin, '__file__', '') or '.').resolve() == TEST_ROOT / 'conftest.py':
            return plugin
    raise AssertionError('test/conftest.py is not loaded')


def names_of_tests(path: Path) -> set[str]:
    """The names of the test functions and classes at the top of a test file."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    names |= {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
              if isinstance(t, ast.Name)}  # a Hypothesis machine's TestCase
    return {n for n in names if n.startswith(('test', 'Test'))}


def tier_problems(root: Path, tiers: dict[str, str], of_test: dict[str, str]) -> list[str]:
    """Return what is wrong with the tables: files in no tier or two, names of nothing."""
    files = sorted(p.relative_to(root).as_posix() for p in root.rglob('test_*.py'))
    listed = [(path, tier) for tier, paths in tiers.items() for path in paths.split()]
    problems = []
    for path in files:
        where = [tier for p, tier in listed if p == path]
        if len(where) != 1:
            problems.append(f'{path}: in {len(where)} tiers {where}')
    problems += [f'{p}: no such test file' for p, _ in listed if p not in files]
    for name, tier in of_test.items():
        path, _, test = name.partition('::')
        if tier not in tiers:
            problems.append(f'{name}: no tier {tier!r}')
        elif path not in files or test not in names_of_tests(root / path):
            problems.append(f'{name}: no such test')
    return problems


def test_every_test_file_is_in_exactly_one_tier(conftest):
    assert tier_problems(TEST_ROOT, conftest.TIERS, conftest.TIER_OF_TEST) == []
    assert set(conftest.TIERS) == {'unit', 'process', 'slow'}


def test_a_test_is_marked_with_its_tier(conftest, request):
    assert request.node.get_closest_marker('unit') is not None  # this file's tier
    assert request.node.get_closest_marker('slow') is None
    tier_of = conftest.tier_of
    assert tier_of('selfstab_ros/supervisor/test_arbiter.py::test_config_is_checked') == 'unit'
    assert tier_of('selfstab_ros/supervisor/test_arbiter.py::TestArbiterMachine::runTest') == (
        'slow')
    assert tier_of('selfstab_ros/ros/test_fleet.py::test_executor_under_fleet_load_answers_'
                   'every_state_then_watchdogs_stop[events]') == 'slow'
    assert tier_of('selfstab_ros/ros/test_replay.py::test_replay_cli_errors_are_clear') == (
        'process')
    assert tier_of('selfstab_ros/test_new.py::test_x') is None


def test_the_check_finds_a_missing_file_a_double_and_a_stale_name(tmp_path):
    for rel in ('a/test_one.py', 'a/test_two.py', 'test_three.py'):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text('def test_x():\n    pass\n\n\nclass TestY:\n    pass\n')
    tiers = {'unit': 'a/test_one.py test_three.py', 'slow': 'a/test_one.py a/test_gone.py'}
    of_test = {'test_three.py::test_x': 'slow', 'test_three.py::TestY': 'unit',
               'test_three.py::test_z': 'slow', 'a/test_two.py::test_x': 'fast'}
    assert tier_problems(tmp_path, tiers, of_test) == [
        "a/test_one.py: in 2 tiers ['unit', 'slow']",
        'a/test_two.py: in 0 tiers []',
        'a/test_gone.py: no such test file',
        'test_three.py::test_z: no such test',
        "a/test_two.py::test_x: no tier 'fast'"]
