"""The import contract: one direction, layers, no cycles (docs/architecture.md).

1. ``sim_bridge`` may use ``selfstab_ros``; ``selfstab_ros`` never uses ``sim_bridge``.
2. No import cycle between ``selfstab_ros`` modules, counting module-level imports (those that
   run when a module is loaded, and those under ``TYPE_CHECKING``: a type is a dependency too);
   an import inside a function is lazy and not counted.
3. Layers: the pure layers (``core``, ``worlds``, the arbiter, the recording format modules)
   import no rclpy, no pybullet and, of this package, only pure modules (so nothing of
   ``ros/``, ``cli/``, ``supervisor/node.py``), anywhere in the file, lazily or not; ``cli/`` is
   the composition root, imported by nothing but itself.

The checks read the source with ``ast`` (nothing is imported), so they are fast and a
violation is named by file and import; the tests at the end run them on a small synthetic
package in ``tmp_path`` to show that each one fails on a violation.
"""
from __future__ import annotations

import ast
from collections.abc import Iterable
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# No exception: the PyBullet lander reaches the learning code through Gymnasium's registry
# (sim_bridge.envs registers it; the selfstab command, the composition root, loads that plugin
# by name, see selfstab_ros/cli/__init__.py PLUGINS).
ALLOWED: set[tuple[str, str]] = set()

#: modules (dotted-name patterns) that must stay pure: plain Python/numpy, no ROS, no physics
PURE = ('selfstab_ros', 'selfstab_ros.core', 'selfstab_ros.core.*', 'selfstab_ros.worlds',
        'selfstab_ros.worlds.*', 'selfstab_ros.supervisor.arbiter',
        'selfstab_ros.supervisor.arbiter_parts', 'selfstab_ros.supervisor.status',
        'selfstab_ros.supervisor.cdr', 'selfstab_ros.resources',
        'selfstab_ros.recording.' + '{adaptive_qos,bag,bagmeta,counting,damage,errors,fuzz,info,'
        'mcapfile,playback,qos,reader,records,reindex,schemas,writer}')
#: top-level packages no pure module may import: ROS (rclpy, messages) and physics
IMPURE_TOPS = ('rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'builtin_interfaces', 'std_msgs',
               'std_srvs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'diagnostic_msgs',
               'lifecycle_msgs', 'rcl_interfaces', 'rosgraph_msgs', 'pybullet', 'pybullet_data',
               'sim_bridge')


def _expand(patterns: Iterable[str]) -> list[str]:
    out = []
    for p in patterns:
        if '{' in p:
            head, rest = p.split('{', 1)
            names, tail = rest.split('}', 1)
            out += [head + n + tail for n in names.split(',')]
        else:
            out.append(p)
    return out


def modules(root: Path, package: str) -> dict[str, Path]:
    """Return every module of ``package`` under ``root``: dotted name -> file."""
    found = {}
    for path in sorted((root / package).rglob('*.py')):
        parts = list(path.relative_to(root).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts.pop()
        found['.'.join(parts)] = path
    return found


def _load_time(body: list[ast.stmt]) -> Iterable[ast.Import | ast.ImportFrom]:
    """Yield the module-level imports: those run on load and those under ``TYPE_CHECKING``."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        else:  # if/try/with/for/while/class bodies run on load
            for field in ('body', 'orelse', 'finalbody'):
                yield from _load_time([n for n in getattr(node, field, []) or []
                                       if isinstance(n, ast.stmt)])
            for handler in getattr(node, 'handlers', []) or []:
                yield from _load_time(handler.body)


def imports(path: Path, name: str, known: Iterable[str], module_level: bool) -> set[str]:
    """Return the modules ``path`` (module ``name``) imports, relative imports resolved.

    ``from a.b import c`` counts as ``a.b.c`` when that is a module in ``known``, else ``a.b``.
    """
    known = set(known)
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found: set[str] = set()
    every = (n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)))
    for node in (_load_time(tree.body) if module_level else every):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
            continue
        base = node.module or ''
        if node.level:
            anchor = package.split('.')
            anchor = anchor[:len(anchor) - (node.level - 1)]
            base = '.'.join([*anchor, base] if base else anchor)
        for alias in node.names:
            sub = f'{base}.{alias.name}'
            found.add(sub if sub in known else base)
    return found


def find_cycles(root: Path, package: str) -> list[list[str]]:
    """Return the import cycles among ``package``'s modules (module-level imports)."""
    mods = modules(root, package)
    graph = {m: sorted(i for i in imports(p, m, mods, True) if i in mods and i != m)
             for m, p in mods.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(_one_cycle(graph, sorted(component)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def _one_cycle(graph: dict[str, list[str]], component: list[str]) -> list[str]:
    """Return one cycle through the component's first module: a -> b -> ... -> a."""
    inside, start = set(component), component[0]
    paths = {start: [start]}
    todo = [start]
    while todo:
        v = todo.pop(0)
        for w in graph[v]:
            if w == start:
                return [*paths[v], start]
            if w in inside and w not in paths:
                paths[w] = [*paths[v], w]
                todo.append(w)
    return component


def _matches(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch(name, p) for p in _expand(patterns))


def layer_violations(root: Path, package: str, pure: Iterable[str] = PURE,
                     impure_tops: Iterable[str] = IMPURE_TOPS) -> list[str]:
    """Return 'module imports name' for each import that breaks the layers (module doc, 3)."""
    mods = modules(root, package)
    pure = list(pure)
    bad = []
    for name, path in mods.items():
        if name == f'{package}.cli' or name.startswith(f'{package}.cli.'):
            continue
        for target in sorted(imports(path, name, mods, module_level=False)):
            if target == f'{package}.cli' or target.startswith(f'{package}.cli.'):
                bad.append(f'{name} imports {target} (cli/ is imported by nothing but itself)')
            elif not _matches(name, pure):
                continue
            elif target.split('.')[0] in impure_tops:
                bad.append(f'{name} (pure) imports {target}')
            elif target.split('.')[0] == package and not _matches(target, pure):
                bad.append(f'{name} (pure) imports {target}, which is not pure')
    return bad


def foreign_imports(root: Path, package: str, foreign: str) -> set[tuple[str, str]]:
    """Return (file, import) for every import of the package ``foreign`` in ``package``."""
    mods = modules(root, package)
    found = set()
    for name, path in mods.items():
        for target in imports(path, name, mods, module_level=False):
            if target == foreign or target.startswith(f'{foreign}.'):
                found.add((path.relative_to(root).as_posix(), target))
    return found


# --- the contract, on this repository --------------------------------------------------------

def test_selfstab_ros_never_imports_sim_bridge():
    found = foreign_imports(ROOT, 'selfstab_ros', 'sim_bridge')
    assert found <= ALLOWED, sorted(found - ALLOWED)


def test_no_import_cycles_between_selfstab_ros_modules():
    cycles = find_cycles(ROOT, 'selfstab_ros')
    for cycle in cycles:
        print('import cycle: ' + ' -> '.join(cycle))
    assert not cycles, [' -> '.join(c) for c in cycles]


def test_the_pure_layers_import_no_ros_no_physics_and_nobody_imports_the_cli():
    bad = layer_violations(ROOT, 'selfstab_ros')
    assert not bad, bad


def test_sim_bridge_does_not_import_the_cli_either():
    assert not foreign_imports(ROOT, 'sim_bridge', 'selfstab_ros.cli')


def test_every_pure_pattern_names_modules_that_exist():
    mods = modules(ROOT, 'selfstab_ros')
    for pattern in _expand(PURE):
        assert any(fnmatch(m, pattern) for m in mods), pattern


# --- each check fails on a violation: a synthetic package ------------------------------------

def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding='utf-8')
    return root


CLEAN = {
    'pkg/__init__.py': '',
    'pkg/core/__init__.py': 'from pkg.core.model import Model\n',
    'pkg/core/model.py': 'import numpy as np\nfrom . import errors\n',
    'pkg/core/errors.py': '',
    'pkg/node.py': 'import rclpy\nfrom pkg.core import Model\n',
    'pkg/cli/__init__.py': 'def main():\n    from pkg.cli import check\n',
    'pkg/cli/check.py': 'from pkg.node import rclpy\nimport pkg.cli\n',
    'pkg/report.py': 'from pkg.core import Model\n',
    'pkg/experiment.py': 'from pkg import report\n\ndef later():\n    import pkg.node\n',
}
SYNTHETIC_PURE = ('pkg', 'pkg.core', 'pkg.core.*')


def test_the_checks_pass_a_clean_synthetic_package(tmp_path):
    root = _tree(tmp_path, CLEAN)
    assert find_cycles(root, 'pkg') == []  # an import in a function is lazy
    assert layer_violations(root, 'pkg', SYNTHETIC_PURE) == []
    assert foreign_imports(root, 'pkg', 'sim_bridge') == set()


def test_a_cycle_is_found_and_printed(tmp_path, capsys):
    root = _tree(tmp_path, {**CLEAN, 'pkg/report.py': (  # a type is a dependency too
        'from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
        '    from pkg.experiment import Result\n'),
                            'pkg/core/errors.py': 'from .. import core\n'})
    cycles = find_cycles(root, 'pkg')
    assert sorted(map(tuple, cycles)) == [
        ('pkg.core', 'pkg.core.model', 'pkg.core.errors', 'pkg.core'),
        ('pkg.experiment', 'pkg.report', 'pkg.experiment')]
    for cycle in cycles:
        print('import cycle: ' + ' -> '.join(cycle))
    out = capsys.readouterr().out
    assert 'import cycle: pkg.experiment -> pkg.report -> pkg.experiment' in out


def test_layer_violations_are_found(tmp_path):
    root = _tree(tmp_path, {
        **CLEAN,
        'pkg/core/model.py': 'def f():\n    import rclpy.node\n',  # lazy: still not pure
        'pkg/core/errors.py': 'from pkg.node import X\n',
        'pkg/experiment.py': 'from pkg.cli.check import main\n',
        'pkg/core/sim.py': 'import pybullet as p\n'})
    assert sorted(layer_violations(root, 'pkg', SYNTHETIC_PURE)) == [
        'pkg.core.errors (pure) imports pkg.node, which is not pure',
        'pkg.core.model (pure) imports rclpy.node',
        'pkg.core.sim (pure) imports pybullet',
        'pkg.experiment imports pkg.cli.check (cli/ is imported by nothing but itself)']


def test_a_sim_bridge_import_is_found_even_inside_a_function(tmp_path):
    root = _tree(tmp_path, {**CLEAN, 'pkg/node.py': (
        'def f():\n    from sim_bridge.worlds import pybullet_grid\n')})
    assert foreign_imports(root, 'pkg', 'sim_bridge') == {('pkg/node.py', 'sim_bridge.worlds')}
