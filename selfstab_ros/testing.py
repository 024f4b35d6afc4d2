"""Test support for rclpy nodes: a private context with an executor spun in the calling thread.

Used by this package's tests and usable by a robot stack's own: nodes built with
``context=harness.context`` never meet another test's nodes in the same process.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

DEFAULT_TIMEOUT = 15.0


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
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            # spin_once runs one ready callback; 50 ms keeps a test that publishes from its
            # predicate from flooding the executor and starving other subscriptions.
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        """Destroy the added nodes (last first), the executor and the context."""
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
