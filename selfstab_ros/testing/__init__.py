"""Test support: a private rclpy context and executor, node processes, a maze-like model.

Used by this package's tests and benchmarks and usable by a robot stack's own: nodes built
with ``context=harness.context`` never meet another test's nodes in the same process.
:mod:`selfstab_ros.testing.synthetic` writes a seeded, supervised grid run to MCAP (the what-if,
recording and benchmark fixture).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from selfstab_ros.worlds.maze import MOVES, maze_safety_model

DEFAULT_TIMEOUT = 15.0


def spin_executor_until(executor: Any, predicate: Callable[[], bool],
                        timeout: float = DEFAULT_TIMEOUT, what: str = 'condition') -> bool:
    """Spin ``executor`` until ``predicate()`` holds and return True; AssertionError on timeout."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        # spin_once runs one ready callback; 50 ms keeps a test that publishes from its
        # predicate from flooding the executor and starving other subscriptions.
        executor.spin_once(timeout_sec=0.05)
    return True


class RosHarness:
    """A private ``Context`` and ``SingleThreadedExecutor``; ``close`` destroys what was added.

    ``timeout`` (class attribute) is the default wait of :meth:`spin_until`.
    """

    timeout = DEFAULT_TIMEOUT

    def __init__(self) -> None:
        """Initialise rclpy in a fresh context."""
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Any] = []

    def add(self, node: Any) -> Any:
        """Spin ``node`` on the harness executor from now on; return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float | None = None,
                   what: str = 'condition') -> bool:
        """Spin until ``predicate()`` holds and return True; raise AssertionError on timeout."""
        return spin_executor_until(self.executor, predicate,
                                   self.timeout if timeout is None else timeout, what)

    def close(self) -> None:
        """Destroy the added nodes (last first), the executor and the context."""
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


#: N S E W as (row, column) changes; N decreases the row.
#: the maze's move table (``selfstab_ros.worlds.maze.MOVES``) keyed by action index.
GRID_MOVES = dict(enumerate(MOVES))


def maze_like_model(path: str | os.PathLike[str], *, learned: bool = True) -> Path:
    """Save the maze's model shape: L (1,1)-(20,20), Z (6,6)-(15,15), Manhattan, unit moves.

    ``learned``: Omega holds every move from every safe cell and Psi every safe cell (else both
    are empty, a model to learn into). Returns the path written.
    """
    model = maze_safety_model()
    if learned:
        for r in range(6, 16):
            for c in range(6, 16):
                for a, (dr, dc) in GRID_MOVES.items():
                    model.observe((r, c), a, (r + dr, c + dc))
    return model.save(path)


def start_node_process(module: str, args: list[str], log: Path,
                       cwd: str | os.PathLike[str] | None = None) -> subprocess.Popen[bytes]:
    """Start ``python -m module --ros-args *args`` with output to ``log`` (a full pipe blocks).

    The child inherits the environment (so the test's ROS_DOMAIN_ID and discovery range);
    ``proc.log`` is the log path.
    """
    out = open(log, 'wb')  # noqa: SIM115 -- handed to the child, closed right after
    proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args], cwd=cwd,
                            env=dict(os.environ), stdout=out, stderr=subprocess.STDOUT)
    out.close()
    proc.log = log  # type: ignore[attr-defined]
    return proc


def stop_process(proc: subprocess.Popen[Any], timeout: float = 15.0) -> int:
    """Interrupt like Ctrl-C; kill if it does not exit in ``timeout`` s; return its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode
