"""Test support: a private rclpy context and executor, node processes, a maze-like model.

``LockStep`` and ``wait_until_active`` talk to a ``paired`` supervisor as the lock-step bridge
does: once it is active, state k then nominal k, one command back per pair.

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


def wait_until_active(node: Any, executor: Any, supervisor: str,
                      timeout: float = DEFAULT_TIMEOUT) -> None:
    """Spin until the lifecycle node ``supervisor`` (full name) answers ``~/get_state``: active.

    Seeing the stop command is no such sign: an unconfigured supervisor publishes it too, and
    it ignores input until configured, so a pair sent then loses its first half.
    """
    from lifecycle_msgs.srv import GetState

    from selfstab_ros.ros.call import await_answer
    client = node.create_client(GetState, f'{supervisor}/get_state')
    deadline = time.monotonic() + timeout
    try:
        while True:
            left = max(deadline - time.monotonic(), 0.0)
            spin_executor_until(executor, client.service_is_ready, left,
                                f'{supervisor}/get_state')
            # an answer lost right after discovery is asked for again (tools/call.py)
            answer = await_answer(client, GetState.Request(),
                                  lambda: executor.spin_once(timeout_sec=0.05), deadline)
            if answer is None:
                raise AssertionError(f'timed out after {timeout} s waiting for the answer of '
                                     f'{supervisor}/get_state')
            label = answer.current_state.label
            if label == 'active':
                return
            if time.monotonic() > deadline:
                raise AssertionError(f'{supervisor} still {label} after {timeout} s')
            executor.spin_once(timeout_sec=0.05)
    finally:
        node.destroy_client(client)


class LockStep:
    """The policy's half of the ``paired`` trigger's lock-step protocol: state k, then nominal k.

    The order the supervisor's pairing is built for (docs/arbiter.md): a state waiting for its
    first nominal gets ``nominal_timeout`` before the watchdog stops, and a state left over
    from a broken pair is replaced by the next state instead of being paired with the next
    nominal. ``cmds`` is the list the test's ``cmd`` subscription appends to; ``value`` turns
    one entry into what :meth:`send` returns.
    """

    def __init__(self, executor: Any, state_pub: Any, nominal_pub: Any, cmds: list[Any], *,
                 value: Callable[[Any], Any] = lambda cmd: cmd,
                 timeout: float = DEFAULT_TIMEOUT) -> None:
        """Send through ``state_pub`` and ``nominal_pub``; read the answers from ``cmds``."""
        self.executor = executor
        self.state_pub = state_pub
        self.nominal_pub = nominal_pub
        self.cmds = cmds
        self.value = value
        self.timeout = timeout

    def _publish(self, state: Any, nominal: Any) -> int:
        n = len(self.cmds)
        self.state_pub.publish(state)
        if nominal is not None:
            self.nominal_pub.publish(nominal)
        return n

    def sync(self, state: Any, nominal: Any, expect: Any) -> list[Any]:
        """Send one pair, spin until its answer ``expect`` came; return the values before it.

        For a pair sent while the watchdog publishes the stop (before the first state, or
        while the last state was bad): its stops may come before the answer (published
        earlier by the same writer, so never after it). Once this returns every command
        before the answer has arrived, and the next :meth:`send` reads its own answer.
        """
        n = self._publish(state, nominal)
        spin_executor_until(self.executor, lambda: expect in map(self.value, self.cmds[n:]),
                            self.timeout, f'the answer {expect!r} to the pair')
        values = [self.value(c) for c in self.cmds[n:]]
        return values[:values.index(expect)]

    def send(self, state: Any, nominal: Any) -> Any:
        """Send one pair (``nominal`` None: the state alone); return the next command's value."""
        n = self._publish(state, nominal)
        spin_executor_until(self.executor, lambda: len(self.cmds) > n, self.timeout,
                            'a cmd')
        return self.value(self.cmds[n])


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


#: The grid's actions as a twist robot's commands, ``(linear.x, angular.z)``: N forward, S back,
#: E turn right, W turn left (the tests' twist supervisor; stop and hold are zero).
GRID_TWISTS = {'N': (0.5, 0.0), 'S': (-0.5, 0.0), 'E': (0.0, -1.0), 'W': (0.0, 1.0)}


def twist_commands(*, hold: bool = True) -> dict[str, dict[str, dict[str, float]]]:
    """Return the twist supervisor's ``commands``, nested as in a parameter file.

    :data:`GRID_TWISTS` for N S E W; stop (and, with ``hold``, hold) the zero twist.
    """
    commands = {name: {'linear': {'x': vx}, 'angular': {'z': wz}}
                for name, (vx, wz) in GRID_TWISTS.items()}
    for name in ('stop', 'hold') if hold else ('stop',):
        commands[name] = {'linear': {'x': 0.0}, 'angular': {'z': 0.0}}
    return commands


def twist_command_overrides() -> list[str]:
    """Return :data:`GRID_TWISTS` as ``-p`` values (``commands.N.linear.x:=0.5``, ...)."""
    return [f'commands.{name}.{field}:={value}' for name, (vx, wz) in GRID_TWISTS.items()
            for field, value in (('linear.x', vx), ('angular.z', wz))]


def twist_params_file(path: str | os.PathLike[str], *, hold: bool = True,
                      **params: Any) -> Path:
    """Write the twist supervisor's parameter file (``/**: ros__parameters:``) to ``path``.

    It holds the grid's actions N S E W, ``nominal_type`` and ``cmd_type`` twist and
    :func:`twist_commands`; ``params`` add or replace entries (e.g. ``cmd_type='twist_stamped'``,
    ``trigger='state'``). Returns the path written.
    """
    import yaml

    class Quoted(yaml.SafeDumper):
        """Every string single-quoted: rcl's parser reads a bare N as a boolean."""

    Quoted.add_representer(str, lambda dumper, value: dumper.represent_scalar(
        'tag:yaml.org,2002:str', value, style="'"))
    values = {'actions': ['N', 'S', 'E', 'W'], 'nominal_type': 'twist', 'cmd_type': 'twist',
              'commands': twist_commands(hold=hold), **params}
    out = Path(path)
    out.write_text(yaml.dump({'/**': {'ros__parameters': values}}, Dumper=Quoted,
                             sort_keys=False), encoding='utf-8')
    return out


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
