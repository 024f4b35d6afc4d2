"""The launch files, tested without ``launch`` (not installable here): they compile, and every
executable, parameter file, model, parameter and topic they name exists.
"""
from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

import pytest

from selfstab_ros.ros import recorder as recorder_node
from selfstab_ros.supervisor import params as supervisor_params
from sim_bridge import bridge_node, policy_node

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = sorted((ROOT / 'launch').glob('*.py'))
LAYOUTS = ('open', 'walls')


def entry_points() -> dict[str, str]:
    text = (ROOT / 'setup.py').read_text()
    return dict(re.findall(r"'(\w+) = ([\w.]+):main'", text))


def nodes(tree: ast.AST) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', '')) == 'Node']


def keyword(call: ast.Call, name: str) -> ast.AST | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def declared(executable: str) -> set[str]:
    specs = {'sim_bridge': bridge_node.PARAMETERS, 'supervisor': supervisor_params.PARAMETERS,
             'policy': policy_node.PARAMETERS, 'recorder': recorder_node.PARAMETERS}
    return {spec.name for spec in specs[executable]}


def interface_topics() -> set[str]:
    text = (ROOT / 'docs' / 'interfaces.md').read_text()
    return set(re.findall(r'^\| `([\w/]+)` \|', text, flags=re.M))


def test_there_are_launch_files():
    assert {p.name for p in LAUNCH} >= {'sim_grid.launch.py', 'sim_lander.launch.py'}


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_launch_file_compiles_and_defines_the_description(path):
    tree = ast.parse(path.read_text(), str(path))
    compile(tree, str(path), 'exec')
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_every_executable_exists(path):
    scripts = entry_points()
    calls = nodes(ast.parse(path.read_text()))
    assert calls
    for call in calls:
        assert ast.literal_eval(keyword(call, 'package')) == 'selfstab_ros'
        exe = ast.literal_eval(keyword(call, 'executable'))
        assert exe in scripts, f'{path.name}: no console script {exe!r} in setup.py'
        assert importlib.util.find_spec(scripts[exe]) is not None, scripts[exe]


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_every_file_it_names_exists(path):
    tree = ast.parse(path.read_text())
    names = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
             and isinstance(n.value, str) and re.search(r'\.(yaml|npz|txt)$', n.value)]
    assert names
    for name in names:
        if name == '_model.npz':  # ['maze_', layout, '_model.npz'], for every layout
            for layout in LAYOUTS:
                assert (ROOT / 'config' / 'models' / f'maze_{layout}_model.npz').is_file()
            continue
        where = ROOT / 'config' / ('models' if name.endswith('.npz') else '') / name
        assert where.is_file(), f'{path.name} names {name}, missing at {where}'


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_every_parameter_it_sets_is_declared(path):
    for call in nodes(ast.parse(path.read_text())):
        exe = ast.literal_eval(keyword(call, 'executable'))
        params = keyword(call, 'parameters')
        keys = [k.value for d in ast.walk(params) if isinstance(d, ast.Dict) for k in d.keys]
        unknown = set(keys) - declared(exe)
        assert not unknown, f'{path.name}: {exe} does not declare {sorted(unknown)}'


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_every_topic_is_in_the_interface_contract(path):
    topics = interface_topics()
    assert {'state', 'cmd', 'nominal_cmd', 'episodes', 'perturbations', '/clock'} <= topics
    sources = {'sim_bridge': ROOT / 'sim_bridge' / 'bridge_node.py',
               'policy': ROOT / 'sim_bridge' / 'policy_node.py',
               'supervisor': ROOT / 'selfstab_ros' / 'ros' / 'supervisor_node.py'}
    for call in nodes(ast.parse(path.read_text())):
        exe = ast.literal_eval(keyword(call, 'executable'))
        remaps = keyword(call, 'remappings')
        if remaps is not None:
            for src, _dst in ast.literal_eval(remaps):
                assert src in topics, f'{path.name} remaps {src!r}, not a contract topic'
        if exe in sources:
            used = re.findall(r"create_(?:publisher|subscription)\([^,]+, '([\w/]+)'",
                              sources[exe].read_text().replace('\n', ' '))
            assert used and set(used) <= topics, (exe, used)
