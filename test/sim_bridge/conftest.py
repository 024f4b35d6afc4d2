"""Fixtures of the sim bridge tests: a private rclpy context and executor, a recorder of every
topic of the graph, and node processes that are always stopped.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.testing import RosHarness

ROOT = Path(__file__).resolve().parents[2]
GRID_YAML = ROOT / 'config' / 'supervisor_grid.yaml'
LANDER_YAML = ROOT / 'config' / 'supervisor_lander.yaml'
TIMEOUT = 40.0
#: Generous supervisor timeouts: a loaded machine must not make inputs stale by accident. A slow
#: watchdog (rate_hz) too: in paired mode it stops at once when a state has come but its nominal
#: not yet, and that stop would answer the first state in place of the paired command.
SUPERVISOR_TIMEOUTS = {'state_timeout': 10.0, 'nominal_timeout': 10.0, 'rate_hz': 1.0}


def overrides(params: dict[str, Any]) -> list[Parameter]:
    """Return parameter overrides for a node."""
    return [Parameter(k, value=v) for k, v in params.items()]


class Ros(RosHarness):
    """A private context and executor; nodes added here are destroyed by ``close``."""

    timeout = TIMEOUT


class Watcher:
    """Subscribes to every topic of the graph and keeps what arrives."""

    def __init__(self, ros: Ros, name: str = 'watcher') -> None:
        self.node = ros.add(Node(name, context=ros.context))
        self.states: list[list[float]] = []
        self.cmds: list[int] = []
        self.nominals: list[int] = []
        self.episodes: list[dict] = []
        self.perturbations: list[dict] = []
        self.events: list[dict] = []
        n = self.node
        n.create_subscription(Float64MultiArray, 'state',
                              lambda m: self.states.append(list(m.data)), 1000)
        n.create_subscription(Int32, 'cmd', lambda m: self.cmds.append(m.data), 1000)
        n.create_subscription(Int32, 'nominal_cmd', lambda m: self.nominals.append(m.data), 1000)
        n.create_subscription(String, 'episodes',
                              lambda m: self.episodes.append(json.loads(m.data)), 1000)
        n.create_subscription(String, 'perturbations',
                              lambda m: self.perturbations.append(json.loads(m.data)), 1000)
        n.create_subscription(String, 'supervisor_events',
                              lambda m: self.events.append(json.loads(m.data)), 1000)

    def excursions(self, perturbed_only: bool = True) -> list[dict]:
        return [x for e in self.episodes for x in e['excursions']
                if x['perturbed'] or not perturbed_only]


class Graph:
    """What a test gets from the ``graph`` fixture: the executor side and the helpers."""

    ROOT = ROOT
    GRID_YAML = GRID_YAML
    LANDER_YAML = LANDER_YAML
    SUPERVISOR_TIMEOUTS = SUPERVISOR_TIMEOUTS

    def __init__(self, tmp_path: Path, processes) -> None:
        self.ros: Ros | None = Ros()
        self.tmp_path = tmp_path
        self.processes = processes  # the node_processes fixture of test/conftest.py
        self.overrides = overrides

    def watcher(self, name: str = 'watcher') -> Watcher:
        return Watcher(self.ros, name)

    def spin_until(self, predicate, timeout: float = TIMEOUT, what: str = 'condition') -> None:
        self.ros.spin_until(predicate, timeout, what)

    def start(self, module: str, args: list[str], name: str) -> subprocess.Popen:
        return self.processes.start(module, args, name)

    @property
    def procs(self) -> list[subprocess.Popen]:
        return self.processes.procs

    def logs(self) -> str:
        return self.processes.logs()

    def stop_processes(self) -> list[int]:
        return self.processes.stop_all()

    def close(self) -> None:
        self.stop_processes()
        if self.ros is not None:
            self.ros.close()
            self.ros = None


@pytest.fixture
def graph(tmp_path, node_processes):
    g = Graph(tmp_path, node_processes)
    try:
        yield g
    finally:
        g.close()
