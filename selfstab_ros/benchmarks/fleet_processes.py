"""The processes a ``bench fleet`` point measures, and the children the benchmark starts.

The params files of the supervisors and fleets under test, the relays (the DDS floor) and the
fleet without its decision (``fleet_bare``), started and stopped with Linux ending them if the
benchmark dies, and their CPU time from /proc. The children run
:mod:`selfstab_ros.benchmarks.fleet_child`.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: state and cmd queues: a stall delays messages rather than dropping them
DEPTH = 1000
#: the module the benchmark's children run (``python -m``)
CHILDREN = 'selfstab_ros.benchmarks.fleet_child'


def supervisor_yaml(model: Path, executor: str, fast_path: str = 'auto',
                    best_effort: bool = False) -> str:
    """Return the parameters every supervisor under test gets (the ``/**`` section).

    ``best_effort``: the state and cmd topics best effort (the ``fleet_be`` mode).
    """
    be = ', reliability: best_effort' if best_effort else ''
    return (f'/**:\n  ros__parameters:\n    model_path: {model}\n    trigger: state\n'
            '    rate_hz: 2.0\n    state_timeout: 5.0\n    nominal_timeout: 3600.0\n'
            '    strategy: greedy\n    diagnostics_period: 1.0\n'
            f'    executor: {executor}\n    fast_path: {fast_path}\n'
            f'    qos: {{state: {{depth: {DEPTH}{be}}}, cmd: {{depth: {DEPTH}{be}}}}}\n')


def fleet_yaml(model: Path, robots: Sequence[str], executor: str,
               fast_path: str = 'auto', best_effort: bool = False) -> str:
    """Return the fleet params file: the supervisors' section, then the fleet's."""
    names = ', '.join(f"'{r}'" for r in robots)
    return (supervisor_yaml(model, 'events', fast_path, best_effort)
            + 'fleet:\n  ros__parameters:\n'
            f'    robots: [{names}]\n    fleet_executor: {executor}\n')


# --- the processes under test --------------------------------------------------------------


def relay_fleet_main(robots: Sequence[str], raw: bool = False) -> int:
    """Run one bare relay per robot namespace on one EventsExecutor until interrupted.

    ``raw``: relays of serialized bytes (:func:`supervisor_latency.make_relay`).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from selfstab_ros.benchmarks.supervisor_latency import make_relay
    from selfstab_ros.ros.executors import make_executor, spin
    rclpy.init()
    nodes = []
    try:
        executor = make_executor('events')
        for ns in robots:
            nodes.append(make_relay(namespace=f'/{ns}', raw=raw))
            executor.add_node(nodes[-1])
        spin(executor, nodes[0].context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def bare_fleet_main(params_file: str) -> int:
    """Run the fleet of ``params_file`` with the decision taken out (the ``fleet_bare`` mode).

    Every robot answers a state with the bytes of its latest nominal (the fast path's own
    ``publish_cmd``), and its watchdog tick publishes nothing; everything else (the nodes,
    their services, timers and diagnostics, the executor) is the fleet's own.
    """
    from selfstab_ros.ros import fleet
    from selfstab_ros.ros.supervisor_node import SupervisorNode

    def on_nominal_raw(self: Any, buf: bytes) -> None:
        self.bench_nominal = buf

    def on_state_raw(self: Any, buf: bytes) -> None:
        nominal = getattr(self, 'bench_nominal', None)
        self.publish_cmd(nominal if nominal is not None else self.encoder.stop_bytes)

    def on_timer(self: Any) -> None:
        return None

    # bound when the subscriptions and timers are created, so set before the fleet is built
    SupervisorNode._on_nominal_raw = on_nominal_raw  # type: ignore[method-assign]
    SupervisorNode._on_state_raw = on_state_raw  # type: ignore[method-assign]
    SupervisorNode._on_timer = on_timer  # type: ignore[method-assign]
    fleet.main(['fleet', '--ros-args', '--params-file', params_file])
    return 0


def die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that has Linux end the child (SIGTERM) when the benchmark dies.

    Killed by a signal it cannot answer (SIGKILL, or SIGTERM before its cleanup), the benchmark
    would leave its fleet, relays and shards running, still answering states in its domain
    and loading the machine for every later run. None where there is no ``prctl``.
    """
    if not sys.platform.startswith('linux'):
        return None
    import ctypes
    import signal
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before fork, not after
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def preexec() -> None:
        prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the benchmark died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)
    return preexec


def popen(cmd: list[str]) -> subprocess.Popen[bytes]:
    """Start a process under test, its output discarded; it ends when the benchmark dies."""
    return subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=die_with_parent())


def start_targets(mode: str, robots: Sequence[str], model: Path, tmp: Path,
                  executor: str, fleet_processes: int = 1) -> list[subprocess.Popen[bytes]]:
    """Start the processes under test for ``mode`` (one of ``bench fleet``'s ``MODES``)."""
    py = sys.executable
    if mode == 'fleet_bare':
        path = tmp / 'fleet_bare.yaml'
        path.write_text(fleet_yaml(model, robots, executor))
        return [popen([py, '-m', CHILDREN, json.dumps({'child': 'fleet_bare',
                                                        'params': str(path)})])]
    if mode in ('fleet', 'fleet_msg', 'fleets', 'fleet_be'):
        k = max(1, min(fleet_processes, len(robots))) if mode == 'fleets' else 1
        fast_path = 'disabled' if mode == 'fleet_msg' else 'auto'
        procs = []
        for j in range(k):
            path = tmp / f'fleet_{j}.yaml'
            path.write_text(fleet_yaml(model, robots[j::k], executor, fast_path,
                                       best_effort=mode == 'fleet_be'))
            procs.append(popen([py, '-m', 'selfstab_ros.ros.fleet', '--ros-args',
                                '--params-file', str(path)]))
        return procs
    if mode in ('relay', 'relay_raw'):
        return [popen([py, '-m', CHILDREN, json.dumps(
            {'child': 'relay', 'robots': list(robots), 'raw': mode == 'relay_raw'})])]
    path = tmp / 'supervisor.yaml'
    path.write_text(supervisor_yaml(model, executor))
    return [popen([py, '-m', 'selfstab_ros.ros.supervisor_node', '--ros-args', '--params-file',
                    str(path), '-r', f'__ns:=/{ns}']) for ns in robots]


def stop_all(procs: Sequence[subprocess.Popen[Any]]) -> None:
    """Interrupt every process, then kill what is still running after 10 s."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + 10.0
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def cpu_seconds(pids: Sequence[int]) -> float:
    """Return the user + system CPU seconds the processes used so far (Linux /proc)."""
    tick = os.sysconf('SC_CLK_TCK')
    total = 0.0
    for pid in pids:
        try:
            with open(f'/proc/{pid}/stat', encoding='ascii') as f:
                parts = f.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        total += (int(parts[11]) + int(parts[12])) / tick
    return total
