"""Issue 11: no class in either package is over 300 lines (split the pure part out instead)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from selfstab_ros.core import visited, visited_bounds
from selfstab_ros.supervisor import arbiter, arbiter_parts

LIMIT = 300  # lines per class, decorators and docstring included
ROOT = Path(__file__).resolve().parents[2]


def class_sizes(root: Path, packages: tuple[str, ...] = ('selfstab_ros', 'sim_bridge')
                ) -> dict[str, int]:
    """Return ``module:Class`` -> its number of source lines, for every class under packages."""
    sizes: dict[str, int] = {}
    for package in packages:
        for path in sorted((root / package).rglob('*.py')):
            tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.ClassDef) and node.end_lineno is not None:
                    first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                    key = f'{path.relative_to(root)}:{node.name}'
                    sizes[key] = node.end_lineno - first + 1
    return sizes


def test_every_class_of_both_packages_is_under_the_limit():
    sizes = class_sizes(ROOT)
    assert len(sizes) > 100  # the walk found the packages
    big = {k: v for k, v in sizes.items() if v >= LIMIT}
    assert not big, big


def test_the_walk_counts_what_inspect_counts():
    # The ast count agrees with inspect's for the classes split by issue 11.
    import inspect

    sizes = class_sizes(ROOT, ('selfstab_ros',))
    for module in (arbiter, arbiter_parts, visited, visited_bounds):
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == module.__name__:
                path = Path(inspect.getfile(cls)).resolve().relative_to(ROOT)
                assert sizes[f'{path}:{cls.__name__}'] == len(inspect.getsourcelines(cls)[0])


def test_a_big_class_is_found(tmp_path):
    pkg = tmp_path / 'selfstab_ros'
    pkg.mkdir()
    body = '\n'.join(f'    x{i} = {i}' for i in range(LIMIT))
    (pkg / 'big.py').write_text(f'class Big:\n{body}\n', encoding='utf-8')
    assert class_sizes(tmp_path, ('selfstab_ros',)) == {'selfstab_ros/big.py:Big': LIMIT + 1}


@pytest.mark.parametrize('module', [arbiter, arbiter_parts, visited, visited_bounds],
                         ids=lambda m: m.__name__)
def test_the_split_modules_hold_classes(module):
    assert any(getattr(v, '__module__', None) == module.__name__ for v in vars(module).values()
               if isinstance(v, type))
