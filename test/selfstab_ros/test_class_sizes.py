"""Issue 11: the classes split out of Arbiter and VisitedStates stay small rooms."""
from __future__ import annotations

import inspect

import pytest

from selfstab_ros.core import visited, visited_bounds
from selfstab_ros.supervisor import arbiter, arbiter_parts

LIMIT = 300  # lines per class


@pytest.mark.parametrize('module', [arbiter, arbiter_parts, visited, visited_bounds],
                         ids=lambda m: m.__name__)
def test_every_class_is_under_the_limit(module):
    classes = [c for _, c in inspect.getmembers(module, inspect.isclass)
               if c.__module__ == module.__name__]
    assert classes
    for cls in classes:
        lines = len(inspect.getsourcelines(cls)[0])
        assert lines < LIMIT, f'{module.__name__}.{cls.__name__} has {lines} lines'
