"""sim_bridge's modules import each other in one direction, lazy imports counted.

The demo, the parity check and the twin evaluation share the deployed graph through
``sim_bridge.graph`` (and ``watch``); none of them reaches into another's private parts.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports() -> dict[str, set[str]]:
    """Module -> the sim_bridge modules it imports anywhere in the file (functions included)."""
    names = {p.stem for p in (ROOT / 'sim_bridge').glob('*.py')}
    out: dict[str, set[str]] = {}
    for path in sorted((ROOT / 'sim_bridge').glob('*.py')):
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            module = node.module or '' if isinstance(node, ast.ImportFrom) else ''
            if module == 'sim_bridge':
                found |= {a.name for a in node.names if a.name in names}  # type: ignore[union-attr]
            elif module.startswith('sim_bridge.'):
                found.add(module.split('.')[1])
            elif isinstance(node, ast.Import):
                found |= {a.name.split('.')[1] for a in node.names
                          if a.name.startswith('sim_bridge.')}
        out[path.stem] = found & names - {path.stem}
    return out


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` ([] when there is none)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(v: str) -> list[str]:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                return stack[stack.index(w):] + [w]
            if w not in state and (found := visit(w)):
                return found
        state[v] = 2
        stack.pop()
        return []

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return []


def test_no_cycle_among_sim_bridge_modules_even_through_lazy_imports():
    assert _cycle(_imports()) == []


def test_the_demo_is_imported_by_no_other_module():
    assert [m for m, deps in _imports().items() if 'demo' in deps] == []


def test_the_cycle_finder_finds_a_lazy_cycle():
    assert _cycle({'demo': {'parity'}, 'parity': {'demo'}}) == ['demo', 'parity', 'demo']
    assert _cycle({'demo': {'graph'}, 'parity': {'graph'}, 'graph': set()}) == []
