"""``selfstab bench fleet-calls``: what a safe state costs a fleet process's Python per robot.

N supervisor nodes in one process, on one EventsExecutor as a ``fleet`` process hosts them,
are called in turn (robot 0, 1, ..., N-1, so each call meets another robot's objects, as the
executor's calls do), each with the same serialized safe state, against the bare publish of
a cmd's bytes on each robot's own publisher. There is no load generator and no second process,
so the figures are far less noisy than ``bench fleet``'s CPU per state, whose "supervision in
place" (``fleet`` minus ``fleet_bare``) they take apart:

* ``publish``: ``Publisher.publish`` of the cmd's bytes alone (the floor of rclpy's API);
* ``publish raw``: the C++ ``publish_raw`` under it alone (the floor of the bytes' publish);
* ``state``: the node's whole fast-path state callback (read, decide, publish);
* ``read``: the CDR reader and the state adapter;
* ``arbiter``: ``Arbiter.on_state`` of the read state;
* ``node publish``: the node's publish path of the arbiter's command.

Each figure is the median over ``--rounds`` rounds (and the fastest round) of the time per
robot of one pass over all N, with the executor spun between passes, in ``--repeats`` child
processes (a fresh interpreter each). DDS stays on loopback in the benchmark's domain
(``SELFSTAB_BENCH_DOMAIN_ID``, else ``SELFSTAB_TEST_DOMAIN_ID``, else ``ROS_DOMAIN_ID``, else
one from the process id); nothing leaves the process but the cmds, which no one subscribes
to.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

PARTS = ('publish', 'publish raw', 'state', 'read', 'arbiter', 'node publish')


def measure(robots: int, rounds: int) -> dict[str, tuple[float, float]]:
    """Return part -> (median, fastest) us per robot over ``rounds`` passes of ``robots``.

    Needs rclpy and the ROS environment (domain, discovery range) already set.
    """
    import gc

    import numpy as np
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, Int32

    from selfstab_ros.benchmarks.supervisor_latency import supervisor_params
    from selfstab_ros.ros.executors import make_executor
    from selfstab_ros.ros.supervisor_node import SupervisorNode
    from selfstab_ros.testing import maze_like_model

    context = rclpy.Context()
    rclpy.init(context=context)
    executor = make_executor('events', context=context)
    nodes: list[Any] = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            model = maze_like_model(Path(tmp) / 'grid.npz')
            overrides = [Parameter(k, value=v) for k, v in supervisor_params(model).items()]
            for k in range(robots):
                node = SupervisorNode(namespace=f'/calls{k}', parameter_overrides=overrides,
                                      context=context)
                nodes.append(node)
                executor.add_node(node)
            end = time.monotonic() + 60
            while not all(n.active for n in nodes) and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            if not all(n.active for n in nodes):
                raise RuntimeError('the supervisors did not become active within 60 s')
        state = serialize_message(Float64MultiArray(data=[8.0, 8.0]))  # inside Z
        nominal = serialize_message(Int32(data=1))
        for n in nodes:
            n._on_nominal_raw(nominal)
            n._on_state_raw(state)
        if any(n.arbiter.last.kind.name != 'NOMINAL' for n in nodes):
            raise RuntimeError('a supervisor does not pass the nominal through a safe state')
        gc.collect()
        gc.freeze()
        vector = np.array([8.0, 8.0])
        pubs = [n._cmd_pub for n in nodes]
        arbiters = [n.arbiter for n in nodes]
        adapters = [n.supervision.state_adapter for n in nodes]
        commands = [(n, n.arbiter.last) for n in nodes]

        raws = [p.handle.publish_raw for p in pubs]

        def publish() -> None:
            for p in pubs:
                p.publish(nominal)

        def publish_raw() -> None:
            for p in raws:
                p(nominal)

        def whole() -> None:
            for n in nodes:
                n._on_state_raw(state)

        def read() -> None:
            for a in adapters:
                a.convert_raw(state)

        def arbiter() -> None:
            now = time.monotonic_ns()
            for a in arbiters:
                a.on_state(now, vector)

        def node_publish() -> None:
            for n, c in commands:
                n._publish(c)

        parts: dict[str, Callable[[], None]] = dict(zip(PARTS, (
            publish, publish_raw, whole, read, arbiter, node_publish)))
        times: dict[str, list[float]] = {name: [] for name in PARTS}
        for _ in range(rounds):
            for name, fn in parts.items():
                t0 = time.perf_counter()
                fn()
                times[name].append((time.perf_counter() - t0) / robots * 1e6)
                for _ in range(3 * robots):  # take what was published, as the fleet's loop
                    executor.spin_once(timeout_sec=0)
        return {name: (statistics.median(v), min(v)) for name, v in times.items()}
    finally:
        for n in nodes:
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def run_child(robots: int, rounds: int) -> dict[str, tuple[float, float]]:
    """Measure in a child process (a fresh interpreter); return part -> (median, fastest)."""
    done = subprocess.run([sys.executable, '-m', 'selfstab_ros.benchmarks.fleet_calls',
                           json.dumps({'robots': robots, 'rounds': rounds})],
                          env=dict(os.environ), capture_output=True, text=True, timeout=300,
                          check=False)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or [f'exit code {done.returncode}'])[-1]
        raise RuntimeError(f'the measurement failed: {last}')
    found = json.loads(done.stdout.strip().splitlines()[-1])
    return {k: (float(found[k][0]), float(found[k][1])) for k in PARTS}


def compare(robots: int, rounds: int, repeats: int,
            say: Callable[[str], None] = print) -> list[str]:
    """Run ``repeats`` children; return the table of the parts."""
    from selfstab_ros.ros.network import BENCH_DOMAIN_ENV, confine
    confine(env=BENCH_DOMAIN_ENV)  # the children inherit loopback discovery and the domain
    runs = []
    for r in range(repeats):
        say(f'  run {r + 1}/{repeats} ({robots} robots, {rounds} rounds)')
        runs.append(run_child(robots, rounds))

    def cell(part: str) -> tuple[float, float]:
        return statistics.median(x[part][0] for x in runs), min(x[part][1] for x in runs)

    lines = [f'us per robot per state, {robots} robots called in turn, median of '
             f'{repeats} x {rounds} rounds (fastest round):', '| part | us |', '|---|---|']
    for part in PARTS:
        median, fastest = cell(part)
        lines.append(f'| {part} | {median:.1f} ({fastest:.1f}) |')
    (state, _), (publish, _) = cell('state'), cell('publish')
    lines.append(f'supervision over the bare publish: {state - publish:.1f} us per state')
    return lines


def main(argv: Sequence[str]) -> int:
    """The child: measure with the arguments given as JSON, print the result as JSON."""
    spec = json.loads(argv[0])
    found: dict[str, Any] = dict(measure(int(spec['robots']), int(spec['rounds'])))
    print(json.dumps(found))
    return 0


if __name__ == '__main__':  # the child of run_child, not a command
    sys.exit(main(sys.argv[1:]))
