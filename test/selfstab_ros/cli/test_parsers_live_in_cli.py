"""Command-line parsing lives in ``cli/``: no other module of the package uses ``argparse``.

A domain module offers a typed library function; ``selfstab_ros/cli/<command>.py`` parses the
options and calls it (docs/architecture.md, "Adding a command"). The node executables'
``main``s (``ros/supervisor_node.py``, ``ros/fleet.py``, ``ros/recorder.py``) take ROS
arguments through ``ros.executors.run_node`` and rclpy, never argparse, so they need no
exception. The check reads the source with ``ast`` (nothing is imported); the last tests run it
on a small synthetic tree to show that it fails on a violation and on a stale exception.
"""
from __future__ import annotations

import ast
from collections.abc import Iterable
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]

#: modules (dotted-name patterns) that may still use argparse, each with its reason
ALLOWED = (
    # The composition root: one thin module per command.
    'selfstab_ros.cli.*',
    # The parser class and exit codes every command builds on, the selfstab commands and the
    # sim_bridge ones alike (sim_bridge may not import cli/); it parses nothing itself.
    'selfstab_ros.commandline',
    # A separate package with its own executables (the demo, bench sim, the onboarding
    # example), which the selfstab command loads by module name.
    'sim_bridge.*',
)


def argparse_users(root: Path, packages: Iterable[str],
                   parsers: tuple[str, ...] = ('argparse',)) -> dict[str, Path]:
    """Return the modules under ``root`` that import argparse anywhere: dotted name -> file.

    ``parsers``: the modules that count as parsing (``selfstab_ros.commandline`` too, to find
    the commands, which parse through the package's parser class).
    """
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob('*.py')):
            parts = list(path.relative_to(root).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
            for node in ast.walk(tree):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
                if any(n == m or n.startswith(m + '.') for n in names for m in parsers):
                    found['.'.join(parts)] = path
                    break
    return found


def _allowed(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch(name, p) for p in patterns)


def violations(root: Path, packages: Iterable[str], allowed: Iterable[str]) -> list[str]:
    """Return the modules outside the allow-list that use argparse."""
    allowed = tuple(allowed)
    return sorted(n for n in argparse_users(root, packages) if not _allowed(n, allowed))


def stale(root: Path, packages: Iterable[str], allowed: Iterable[str]) -> list[str]:
    """Return the allow-list entries that no module using argparse needs any more."""
    users = argparse_users(root, packages)
    return [p for p in allowed if not any(fnmatch(n, p) for n in users)]


def test_no_module_outside_cli_parses_a_command_line():
    bad = violations(ROOT, ('selfstab_ros', 'sim_bridge'), ALLOWED)
    assert not bad, (f'{bad} use argparse: put the parser in selfstab_ros/cli/<command>.py '
                     'and give the module a typed library function (docs/architecture.md)')


def test_every_exception_is_still_needed():
    assert not stale(ROOT, ('selfstab_ros', 'sim_bridge'), ALLOWED), (
        'these modules no longer use argparse: delete their ALLOWED lines')


#: what a command module imports to parse: argparse, or the package's parser class
PARSING = ('argparse', 'selfstab_ros.commandline')


def test_the_benchmarks_parse_nothing_and_their_commands_do():
    users = argparse_users(ROOT, ('selfstab_ros',), PARSING)
    for name in ('core_decision', 'supervisor_latency', 'fleet', 'recorder'):
        assert f'selfstab_ros.benchmarks.{name}' not in users
    for name in ('bench_core', 'bench_supervisor', 'bench_fleet', 'bench_recorder'):
        assert f'selfstab_ros.cli.{name}' in users


def test_the_planner_commands_parse_in_cli_and_the_dispatcher_runs_those_modules():
    from selfstab_ros.cli import COMMANDS
    users = argparse_users(ROOT, ('selfstab_ros',), PARSING)
    moved = {'experiment lander': 'experiments.lander',
             'experiment lander-eval': 'experiments.lander_eval',
             'experiment holonomic': 'experiments.holonomic',
             'experiment pushes': 'experiments.pushes', 'train lander': 'learning.train_lander',
             'train lander-transitions': 'learning.lander_transitions',
             'bench planner': 'benchmarks.planner'}
    for command, library in moved.items():
        assert f'selfstab_ros.{library}' not in users
        module = COMMANDS[command][0]
        assert module == 'selfstab_ros.cli.' + command.replace(' ', '_').replace('-', '_')
        assert module in users


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding='utf-8')
    return root


def test_a_parser_outside_cli_is_found_at_any_depth_and_by_any_import_form(tmp_path):
    root = _tree(tmp_path, {
        'pkg/__init__.py': '',
        'pkg/cli/__init__.py': '',
        'pkg/cli/run.py': 'import argparse\n',
        'pkg/bench/__init__.py': '',
        'pkg/bench/plain.py': 'import json\n',
        'pkg/bench/top.py': 'import argparse\n',
        'pkg/bench/lazy.py': 'def main():\n    from argparse import ArgumentParser\n',
        'pkg/bench/aliased.py': 'import os, argparse as ap\n',
    })
    assert violations(root, ('pkg',), ('pkg.cli.*',)) == [
        'pkg.bench.aliased', 'pkg.bench.lazy', 'pkg.bench.top']
    assert violations(root, ('pkg',), ('pkg.cli.*', 'pkg.bench.*')) == []
    assert stale(root, ('pkg',), ('pkg.cli.*', 'pkg.bench.plain')) == ['pkg.bench.plain']
