"""The import contract (docs/architecture.md, "Import direction"): layers, one way, no cycles.

:data:`LAYERS` is the one statement of the layers of ``selfstab_ros``, bottom up. A module may
import modules of its own layer and of the layers below it, never of one above; the layers
without ROS import no rclpy, no ROS message package and no PyBullet. ``sim_bridge`` sits beside
``cli/``: it may import every layer but ``cli/``, and ``selfstab_ros`` never imports it. No
import cycle among the modules of both packages.

Every import counts: at module level, under ``TYPE_CHECKING`` and inside functions (a lazy
import is a dependency all the same), and ``from selfstab_ros.extras import gymnasium`` is an
import of gymnasium. The checks read the source with ``ast`` (nothing is imported), so a
violation is named by module and import; the tests at the end run them on a small synthetic
tree in ``tmp_path`` to show that each one fails on a violation.
"""
from __future__ import annotations

import ast
import functools
from collections.abc import Iterable
from pathlib import Path

from selfstab_ros.extras import LAZY

ROOT = Path(__file__).resolve().parents[2]

#: The layers of ``selfstab_ros``, bottom up: (layer, its subpackages and modules, ROS and
#: physics allowed). '' is the package's ``__init__``.
LAYERS: tuple[tuple[str, tuple[str, ...], bool], ...] = (
    ('core', ('core',), False),  # the paper's machinery
    ('pure', ('', 'worlds', 'supervisor', 'recording', 'offline', 'resources', 'paramsfile',
              'paramspec', 'extras', 'helptext', 'commandline'), False),
    # the decision and its setup, the format, the offline analysis, the parameter spec
    ('ros', ('ros',), True),  # the nodes, their parameters, executors, selfstab call
    ('tools', ('tools', 'testing'), True),  # the runtime commands' work, the test support
    ('lab', ('learning', 'experiments', 'benchmarks'), True),  # the optional extras' code
    ('cli', ('cli',), True),  # the composition root
)
#: the package beside ``cli/``: it may import every layer of ``selfstab_ros`` but ``cli``
BESIDE = 'sim_bridge'

#: Violations the tree has today, each with what removes it. The test fails on any other, and
#: on an entry that is no longer found (then delete it).
KNOWN: set[str] = set()


def ros_or_physics(name: str) -> bool:
    """Return whether the top-level package of ``name`` is ROS (rclpy, messages) or physics."""
    top = name.partition('.')[0]
    return (top in ('rclpy', 'rpyutils', 'builtin_interfaces', 'pybullet', 'pybullet_data',
                    'pybullet_utils')
            or top.startswith('rosidl_') or top.endswith(('_msgs', '_srvs', '_interfaces')))


def modules(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Return every module of ``packages`` under ``root``: dotted name -> file."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob('*.py')):
            parts = list(path.relative_to(root).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            found['.'.join(parts)] = path
    return found


def imports(path: Path, name: str, known: Iterable[str]) -> set[str]:
    """Return every module ``path`` (module ``name``) imports, anywhere in the file.

    Relative imports are resolved; ``from a.b import c`` counts as ``a.b.c`` when that is a
    module in ``known``, else as ``a.b``; ``from <pkg>.extras import gymnasium`` as gymnasium.
    """
    known = set(known)
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found: set[str] = set()
    for node in _import_nodes(path, path.stat().st_mtime_ns):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - (node.level - 1)]
                base = '.'.join([*anchor, base] if base else anchor)
            for alias in node.names:
                sub = f'{base}.{alias.name}'
                if base.endswith('.extras') and alias.name in LAZY:
                    found.add(alias.name)  # the optional package, imported through the guard
                found.add(sub if sub in known else base)
    return found


@functools.cache
def _import_nodes(path: Path, mtime_ns: int) -> tuple[ast.Import | ast.ImportFrom, ...]:
    """The import statements of a file, anywhere in it (parsed once per version of the file)."""
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    return tuple(n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)))


def graph(root: Path, packages: Iterable[str]) -> dict[str, list[str]]:
    """Return module -> the modules of ``packages`` it imports (itself left out)."""
    mods = modules(root, packages)
    return {m: sorted(i for i in imports(p, m, mods) if i in mods and i != m)
            for m, p in mods.items()}


def import_cycles(root: Path, packages: Iterable[str]) -> list[tuple[list[str], list[str]]]:
    """Return (modules, one cycle a -> b -> ... -> a) per set of modules that import each other."""
    edges = graph(root, packages)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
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
                components.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return [(c, _one_cycle(edges, c)) for c in components]


def find_cycles(root: Path, packages: Iterable[str]) -> list[list[str]]:
    """Return one cycle (a -> b -> ... -> a) per set of modules that import each other."""
    return [cycle for _, cycle in import_cycles(root, packages)]


def _one_cycle(edges: dict[str, list[str]], component: list[str]) -> list[str]:
    """Return the shortest cycle through the component's first module: a -> b -> ... -> a."""
    inside, start = set(component), component[0]
    paths = {start: [start]}
    todo = [start]
    while todo:
        v = todo.pop(0)
        for w in edges[v]:
            if w == start:
                return [*paths[v], start]
            if w in inside and w not in paths:
                paths[w] = [*paths[v], w]
                todo.append(w)
    return component


def layer_of(name: str, package: str, layers=LAYERS) -> int | None:
    """Return the rank of the layer of module ``name`` (None: not of ``package``)."""
    parts = name.split('.')
    if parts[0] != package:
        return None
    first = parts[1] if len(parts) > 1 else ''
    for rank, (_, members, _) in enumerate(layers):
        if first in members:
            return rank
    raise AssertionError(f'{name} is in no layer of LAYERS: add {first!r} to one')


def violations(root: Path, package: str, beside: str = BESIDE, layers=LAYERS) -> list[str]:
    """Return one line per import that breaks the layers (see the module docstring)."""
    mods = modules(root, [package, beside])
    top = len(layers) - 1
    bad = []
    for name, path in sorted(mods.items()):
        rank = layer_of(name, package, layers)
        for target in sorted(imports(path, name, mods)):
            to = layer_of(target, package, layers)
            if rank is None:  # beside: any layer but the top one
                if to == top:
                    bad.append(f'{name} imports {target} (layer {layers[to][0]})')
            elif target.partition('.')[0] == beside:
                bad.append(f'{name} imports {target} ({beside} is never imported)')
            elif to is not None and to > rank:
                bad.append(f'{name} ({layers[rank][0]}) imports {target} (layer {layers[to][0]})')
            elif not layers[rank][2] and ros_or_physics(target):
                bad.append(f'{name} ({layers[rank][0]}) imports {target} (ROS)'
                           if not target.startswith('pybullet') else
                           f'{name} ({layers[rank][0]}) imports {target} (physics)')
    return bad


def found_here() -> set[str]:
    """The violations of this repository: layer breaches and cycles, one line each."""
    cycles = {'cycle among ' + ', '.join(modules)
              for modules, _ in import_cycles(ROOT, ['selfstab_ros', BESIDE])}
    return set(violations(ROOT, 'selfstab_ros')) | cycles


# --- the contract, on this repository --------------------------------------------------------

def test_every_module_is_in_a_layer():
    for name in modules(ROOT, ['selfstab_ros']):
        layer_of(name, 'selfstab_ros')  # raises for a subpackage no layer lists


def test_the_layers_hold_and_no_modules_import_each_other():
    for _, cycle in import_cycles(ROOT, ['selfstab_ros', BESIDE]):
        print('import cycle: ' + ' -> '.join(cycle))
    found = found_here()
    assert found - KNOWN == set(), sorted(found - KNOWN)


def test_every_known_violation_is_still_there():
    assert KNOWN - found_here() == set(), 'gone (delete from KNOWN): ' + str(KNOWN - found_here())


def test_the_layer_table_names_what_exists():
    subpackages = {p.name for p in (ROOT / 'selfstab_ros').iterdir()
                   if (p / '__init__.py').is_file()}
    files = {p.stem for p in (ROOT / 'selfstab_ros').glob('*.py') if p.stem != '__init__'}
    listed = [m for _, members, _ in LAYERS for m in members]
    assert len(listed) == len(set(listed)), 'a name in two layers'
    assert set(listed) == subpackages | files | {''}


# --- each check fails on a violation: a synthetic tree ---------------------------------------

SYNTHETIC = (('core', ('core',), False), ('pure', ('', 'fmt', 'extras'), False),
             ('ros', ('node',), True), ('cli', ('cli',), True))

CLEAN = {
    'pkg/__init__.py': '',
    'pkg/extras.py': '',
    'pkg/core/__init__.py': 'from pkg.core.model import Model\n',
    'pkg/core/model.py': 'import numpy as np\nfrom . import errors\n',
    'pkg/core/errors.py': '',
    'pkg/fmt.py': 'from pkg.core import Model\nimport mcap\n',
    'pkg/node.py': 'import rclpy\nfrom pkg.core import Model\nfrom pkg import fmt\n',
    'pkg/cli/__init__.py': 'def main():\n    from pkg.cli import check\n',
    'pkg/cli/check.py': 'from pkg.node import rclpy\n',
    'beside/__init__.py': '',
    'beside/demo.py': 'from pkg.node import Node\nfrom pkg.extras import pybullet\n',
}


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding='utf-8')
    return root


def test_the_checks_pass_a_clean_synthetic_tree(tmp_path):
    root = _tree(tmp_path, CLEAN)
    assert find_cycles(root, ['pkg', 'beside']) == []
    assert violations(root, 'pkg', 'beside', SYNTHETIC) == []


def test_a_cycle_is_found_through_a_lazy_import_and_across_packages(tmp_path):
    root = _tree(tmp_path, {
        **CLEAN,
        'pkg/fmt.py': 'def later():\n    from pkg.core.errors import E\n',  # lazy
        'pkg/core/errors.py': 'from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
                              '    from pkg.fmt import Reader\n',  # a type is one too
        'beside/demo.py': 'def f():\n    from beside import twin\n',
        'beside/twin.py': 'from .demo import f\n'})
    assert sorted(map(tuple, find_cycles(root, ['pkg', 'beside']))) == [
        ('beside.demo', 'beside.twin', 'beside.demo'),
        ('pkg.core.errors', 'pkg.fmt', 'pkg.core.errors')]


def test_layer_violations_are_found_lazy_or_not(tmp_path):
    root = _tree(tmp_path, {
        **CLEAN,
        'pkg/core/model.py': 'from pkg import fmt\n',  # core imports a layer above it
        'pkg/core/errors.py': 'def f():\n    import rclpy.node\n',  # lazy: still ROS
        'pkg/fmt.py': 'def f():\n    from std_msgs.msg import String\n'
                      '    from pkg.extras import pybullet\n    from .node import Node\n',
        'pkg/node.py': 'import beside.demo\n',
        'beside/demo.py': 'from pkg.cli.check import main\n'})
    assert sorted(violations(root, 'pkg', 'beside', SYNTHETIC)) == [
        'beside.demo imports pkg.cli.check (layer cli)',
        'pkg.core.errors (core) imports rclpy.node (ROS)',
        'pkg.core.model (core) imports pkg.fmt (layer pure)',
        'pkg.fmt (pure) imports pkg.node (layer ros)',
        'pkg.fmt (pure) imports pybullet (physics)',
        'pkg.fmt (pure) imports std_msgs.msg (ROS)',
        'pkg.node imports beside.demo (beside is never imported)']


def test_a_module_in_no_layer_is_named(tmp_path):
    root = _tree(tmp_path, {**CLEAN, 'pkg/newthing/__init__.py': ''})
    try:
        violations(root, 'pkg', 'beside', SYNTHETIC)
    except AssertionError as exc:
        assert "pkg.newthing is in no layer of LAYERS: add 'newthing' to one" in str(exc)
    else:
        raise AssertionError('a module in no layer passed')
