"""``selfstab bench supervisor``: end-to-end latency, state in to command out.

Measures the supervisor (``trigger: state``, one cmd per state) against a bare rclpy relay
(subscribe state, publish a preallocated Int32) in the same run, at several state rates, with
the node in the benchmark's process (one SingleThreadedExecutor), in a child process, and with
relay and supervisors in child processes measured simultaneously (so a stall of a loaded
machine hits all of them alike). States are published from a thread on an absolute schedule;
the i-th cmd answers the i-th state (the nodes publish exactly one cmd per state while inputs
are fresh; warm-up cmds differ in value and are discarded). Reports median and p99
latency, the supervisor/relay ratios, and missed control periods (a cmd that arrived after the
next state was due, or never). Discovery stays on loopback in a private ROS domain.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: scenario -> (warm-up state, warm-up nominal, its cmd), (measured state, nominal, its cmd).
#: Warm-up and measurement answer with different cmds, so a late warm-up cmd is never
#: mistaken for an answer to a measured state.
SCENARIOS = {
    'safe': (((8.0, 8.0), 3, 3), ((8.0, 8.0), 2, 2)),
    # (8,3) starts a recovery towards (8,6): nudge E (2); from (3,8) it is S (1).
    'recovering': (((8.0, 3.0), 3, 2), ((3.0, 8.0), 2, 1)),
}
#: queue depth of state and cmd for both nodes: deep enough that a stall on a loaded machine
#: delays messages instead of dropping them (the i-th cmd must answer the i-th state)
DEPTH = 1000


@dataclass(frozen=True)
class Result:
    """One measured run."""

    node: str
    scenario: str
    placement: str
    rate_hz: float
    sent: int
    received: int
    median_us: float
    p99_us: float
    max_us: float
    missed: int
    late_publishes: int


EXECUTORS = {'single_threaded': 'SingleThreadedExecutor', 'events': 'EventsExecutor'}


def executor_kind() -> str:
    """Return the executor of this pass (children inherit it through the environment)."""
    return os.environ.get('SELFSTAB_BENCH_EXECUTOR', 'single_threaded')


def _isolate_network() -> None:
    """Keep DDS discovery on loopback in a domain of our own (before rclpy.init)."""
    from selfstab_ros.ros.network import BENCH_DOMAIN_ENV, confine
    confine(env=BENCH_DOMAIN_ENV)


def supervisor_params(model_path: Path) -> dict[str, Any]:
    """Return the supervisor parameters of the benchmark."""
    return {'model_path': str(model_path), 'trigger': 'state', 'rate_hz': 2.0,
            'state_timeout': 5.0, 'nominal_timeout': 3600.0, 'strategy': 'greedy',
            'diagnostics_period': 1.0, 'qos.state.depth': DEPTH, 'qos.cmd.depth': DEPTH}


def make_relay(context: Any = None, namespace: str = '', raw: bool = False) -> Any:
    """Return a bare relay node: one preallocated Int32 cmd per state.

    The cmd holds the latest nominal: the supervisor's passthrough without the supervision.
    ``raw``: take and send serialized bytes (the supervisor's fast path) instead of messages,
    so nothing is converted to or from Python message objects.
    """
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, Int32

    class RawRelay(Node):
        def __init__(self) -> None:
            super().__init__('relay', namespace=namespace, context=context)
            self._cmd = serialize_message(Int32(data=-1))
            self._pub = self.create_publisher(Int32, 'cmd', DEPTH)
            self.create_subscription(Int32, 'nominal_cmd', self._on_nominal, 10, raw=True)
            self.create_subscription(Float64MultiArray, 'state', self._on_state, DEPTH,
                                     raw=True)

        def _on_nominal(self, buf: bytes) -> None:
            self._cmd = buf

        def _on_state(self, buf: bytes) -> None:
            self._pub.publish(self._cmd)

    if raw:
        return RawRelay()

    class Relay(Node):
        def __init__(self) -> None:
            super().__init__('relay', namespace=namespace, context=context)
            self._msg = Int32(data=-1)
            self._pub = self.create_publisher(Int32, 'cmd', DEPTH)
            self.create_subscription(Int32, 'nominal_cmd', self._on_nominal, 10)
            self.create_subscription(Float64MultiArray, 'state', self._on_state, DEPTH)

        def _on_nominal(self, msg: Any) -> None:
            self._msg.data = msg.data

        def _on_state(self, msg: Any) -> None:
            self._pub.publish(self._msg)

    return Relay()


class Probe:
    """The benchmark's node: publishes states on a schedule, timestamps the cmds."""

    def __init__(self, context: Any, namespace: str) -> None:
        """Create the publishers and the cmd subscription."""
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray, Int32
        self.node = Node('bench_probe', namespace=namespace, context=context)
        self.state_pub = self.node.create_publisher(Float64MultiArray, 'state', DEPTH)
        self.nominal_pub = self.node.create_publisher(Int32, 'nominal_cmd', 10)
        self.node.create_subscription(Int32, 'cmd', self._on_cmd, DEPTH)
        self.received: list[int] = []
        self.values: list[int] = []
        self._state_msg = Float64MultiArray()
        self._nominal_msg = Int32()

    def _on_cmd(self, msg: Any) -> None:
        self.received.append(time.perf_counter_ns())
        self.values.append(msg.data)

    def publish(self, state: Sequence[float], nominal: int | None = None) -> int:
        """Publish one state (and first the nominal, if given); return the publish time."""
        if nominal is not None:
            self._nominal_msg.data = nominal
            self.nominal_pub.publish(self._nominal_msg)
        self._state_msg.data = [float(v) for v in state]
        t = time.perf_counter_ns()
        self.state_pub.publish(self._state_msg)
        return t


def _spin_until(executor: Any, predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f'timed out after {timeout} s waiting for {what}')
        executor.spin_once(timeout_sec=0.01)


def _spin_for(executor: Any, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def _warm_up(executor: Any, probe: Probe, scenario: str, rate_hz: float) -> None:
    (warm_state, warm_nominal, warm_cmd), (_, nominal, _) = SCENARIOS[scenario]
    _spin_until(executor, lambda: probe.state_pub.get_subscription_count() > 0
                and probe.node.count_publishers(probe.node.resolve_topic_name('cmd')) > 0,
                30.0, 'discovery')
    deadline = time.monotonic() + 60.0
    while not (probe.values and probe.values[-1] == warm_cmd):
        if time.monotonic() > deadline:
            raise RuntimeError(f'no cmd {warm_cmd} from the node under test')
        probe.publish(warm_state, warm_nominal)
        _spin_for(executor, 0.05)
    for _ in range(20):  # a short warm-up at the measured rate
        probe.publish(warm_state, warm_nominal)
        _spin_for(executor, 1.0 / rate_hz)
    probe.nominal_pub.publish(type(probe._nominal_msg)(data=nominal))


def measure(executor: Any, probes: Sequence[tuple[Probe, str]], rate_hz: float,
            count: int) -> list[Run]:
    """Warm up until each node answers, then send ``count`` states to each on one schedule.

    With several probes, each period publishes to all of them back to back, the order
    alternating period by period, so a stall of the machine hits every node under test alike.
    """
    for probe, scenario in probes:
        _warm_up(executor, probe, scenario, rate_hz)
    # Quiet before measuring: no cmd of the warm-up may be counted as an answer.
    quiet_since, deadline = time.monotonic(), time.monotonic() + 10.0
    seen = sum(len(p.received) for p, _ in probes)
    while time.monotonic() - quiet_since < 0.5 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        now_seen = sum(len(p.received) for p, _ in probes)
        if now_seen != seen:
            seen, quiet_since = now_seen, time.monotonic()
    for probe, _ in probes:
        probe.received.clear()
        probe.values.clear()
    period_ns = int(1e9 / rate_hz)
    sent: list[list[int]] = [[] for _ in probes]
    states = [SCENARIOS[scenario][1][0] for _, scenario in probes]
    late = [0]
    done = threading.Event()
    order = list(range(len(probes)))

    def publisher() -> None:
        start = time.perf_counter_ns() + 20_000_000
        for i in range(count):
            due = start + i * period_ns
            while True:
                wait = due - time.perf_counter_ns()
                if wait <= 0:
                    break
                time.sleep(wait / 1e9 if wait > 200_000 else 0)
            if time.perf_counter_ns() - due > period_ns // 2:
                late[0] += 1
            for k in (order if i % 2 == 0 else order[::-1]):
                sent[k].append(probes[k][0].publish(states[k]))
        done.set()

    thread = threading.Thread(target=publisher, daemon=True)
    thread.start()
    while not done.is_set():
        executor.spin_once(timeout_sec=0.01)
    thread.join()
    expected = [SCENARIOS[scenario][1][2] for _, scenario in probes]
    end = time.monotonic() + 2.0
    while (any(p.values.count(e) < count for (p, _), e in zip(probes, expected))
           and time.monotonic() < end):
        executor.spin_once(timeout_sec=0.01)
    runs = []
    for k, (probe, _) in enumerate(probes):
        answers = [t for t, v in zip(probe.received, probe.values) if v == expected[k]]
        runs.append(Run(sent[k], answers, late[0], len(probe.received) - len(answers)))
    return runs


@dataclass
class Run:
    """The raw timings of one run: publish times, cmd arrival times, late publishes."""

    sent: list[int]
    received: list[int]
    late: int
    stray: int = 0


def summarize(node: str, scenario: str, placement: str, rate_hz: float,
              runs: list[Run]) -> Result:
    """Match the i-th cmd to the i-th state of each run and pool the statistics of the runs."""
    lat_parts, missed, sent, received, late = [], 0, 0, 0, 0
    period_us = 1e6 / rate_hz
    for run in runs:
        n = min(len(run.sent), len(run.received))
        lat = (np.asarray(run.received[:n], dtype=np.int64)
               - np.asarray(run.sent[:n], dtype=np.int64)) / 1e3
        lat_parts.append(lat)
        missed += int(np.sum(lat > period_us)) + (len(run.sent) - n)
        sent, received, late = sent + len(run.sent), received + len(run.received), late + run.late
    lat = np.concatenate(lat_parts) if lat_parts else np.empty(0)
    if lat.size == 0:
        return Result(node, scenario, placement, rate_hz, sent, received, math.nan, math.nan,
                      math.nan, missed, late)
    return Result(node, scenario, placement, rate_hz, sent, received, float(np.median(lat)),
                  float(np.percentile(lat, 99)), float(np.max(lat)), missed, late)


def run_same_process(kind: str, scenario: str, rate_hz: float, count: int,
                     model_path: Path) -> Run:
    """Node under test and probe on one executor in this process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from selfstab_ros.ros.executors import make_executor
    from selfstab_ros.ros.supervisor_node import SupervisorNode
    context = Context()
    rclpy.init(context=context)
    executor = make_executor(executor_kind(), context)
    ns = f'/bench_same_{kind}'
    nodes = []
    try:
        if kind == 'relay':
            target = make_relay(context, ns)
        else:
            params = supervisor_params(model_path)
            target = SupervisorNode(namespace=ns, context=context, parameter_overrides=[
                Parameter(k, value=v) for k, v in params.items()])
        nodes.append(target)
        probe = Probe(context, ns)
        nodes.append(probe.node)
        for node in nodes:
            executor.add_node(node)
        result = measure(executor, [(probe, scenario)], rate_hz, count)[0]
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
    return result


def _start_child(kind: str, namespace: str, model_path: Path) -> subprocess.Popen[bytes]:
    if kind == 'relay':
        cmd = [sys.executable, '-m', 'selfstab_ros.benchmarks.supervisor_latency',
               '--ros-args', '-r', f'__ns:={namespace}']
    else:
        cmd = [sys.executable, '-m', 'selfstab_ros.ros.supervisor_node', '--ros-args',
               '-r', f'__ns:={namespace}']
        for k, v in {**supervisor_params(model_path), 'executor': executor_kind()}.items():
            cmd += ['-p', f'{k}:={v}']
    return subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _stop_child(child: subprocess.Popen[bytes]) -> None:
    child.terminate()
    try:
        child.wait(timeout=10)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def run_cross_processes(nodes: Sequence[tuple[str, str]], rate_hz: float, count: int,
                        model_path: Path) -> list[Run]:
    """Each node under test in its own child process (``python -m ...``), the probes here.

    With several nodes they are measured simultaneously (see :func:`measure`).
    """
    import rclpy
    from rclpy.context import Context

    from selfstab_ros.ros.executors import make_executor
    namespaces = [f'/bench_cross_{kind}_{scenario}' for kind, scenario in nodes]
    children = [_start_child(kind, ns, model_path) for (kind, _), ns in zip(nodes, namespaces)]
    context = Context()
    rclpy.init(context=context)
    executor = make_executor(executor_kind(), context)
    probes: list[Probe] = []
    try:
        for ns in namespaces:
            probes.append(Probe(context, ns))
            executor.add_node(probes[-1].node)
        runs = measure(executor, [(p, scenario) for p, (_, scenario) in zip(probes, nodes)],
                       rate_hz, count)
    finally:
        for probe in probes:
            executor.remove_node(probe.node)
            probe.node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
        for child in children:
            _stop_child(child)
    return runs


def run_cross_process(kind: str, scenario: str, rate_hz: float, count: int,
                      model_path: Path) -> Run:
    """Node under test in a child process (``python -m ...``), the probe here."""
    return run_cross_processes([(kind, scenario)], rate_hz, count, model_path)[0]


def handler_cost(model_path: Path, calls: int = 5000) -> list[tuple[str, str, float, float]]:
    """Time the state callbacks themselves, publish included, without DDS delivery.

    Calls each node's state callback directly with a state message; the result is the work
    each node adds per state, which load on the machine disturbs far less than a DDS hop.
    Returns (node, scenario, median us, p99 us) rows.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray, Int32

    from selfstab_ros.ros.supervisor_node import SupervisorNode
    context = Context()
    rclpy.init(context=context)
    rows = []
    try:
        for kind, scenario in (('relay', 'safe'), ('supervisor', 'safe'),
                               ('supervisor', 'recovering')):
            _, (state, nominal, _) = SCENARIOS[scenario]
            if kind == 'relay':
                node = make_relay(context, '/bench_handler')
            else:
                node = SupervisorNode(f'supervisor_{scenario}', namespace='/bench_handler',
                                      context=context,
                                      parameter_overrides=[Parameter(k, value=v) for k, v in
                                                           supervisor_params(model_path).items()])
                node.trigger_configure()
                node.trigger_activate()
            node._on_nominal(Int32(data=nominal))
            msg = Float64MultiArray(data=list(state))
            times = np.empty(calls)
            for i in range(calls):
                t = time.perf_counter_ns()
                node._on_state(msg)
                times[i] = (time.perf_counter_ns() - t) / 1e3
                if kind == 'supervisor':
                    node._on_nominal(Int32(data=nominal))  # keep the nominal fresh
            rows.append((kind, scenario, float(np.median(times)),
                         float(np.percentile(times, 99))))
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return rows


def relay_main(argv: Sequence[str]) -> int:
    """Run the bare relay node until interrupted (the cross-process baseline)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from selfstab_ros.ros.executors import make_executor, spin
    rclpy.init(args=['relay', *argv])
    node = None
    try:
        node = make_relay()
        executor = make_executor(executor_kind())
        executor.add_node(node)
        spin(executor, node.context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def table(results: list[Result]) -> str:
    """Return the markdown table, with supervisor/relay ratios per placement and rate."""
    relay = {(r.placement, r.rate_hz): r for r in results if r.node == 'relay'}
    lines = ['| node | scenario | placement | rate Hz | median us | p99 us | max us | '
             'median ratio | p99 ratio | missed | sent/recv |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in results:
        base = relay.get((r.placement, r.rate_hz))
        ratio_m = f'{r.median_us / base.median_us:.2f}' if base and r.node != 'relay' else ''
        ratio_p = f'{r.p99_us / base.p99_us:.2f}' if base and r.node != 'relay' else ''
        lines.append(f'| {r.node} | {r.scenario} | {r.placement} | {r.rate_hz:g} | '
                     f'{r.median_us:.0f} | {r.p99_us:.0f} | {r.max_us:.0f} | {ratio_m} | '
                     f'{ratio_p} | {r.missed} | {r.sent}/{r.received} |')
    return '\n'.join(lines)


PLACEMENTS = {'same': 'same process', 'cross': 'cross process',
              'parallel': 'cross process, simultaneous'}


def _single(run: Any, *args: Any) -> list[Run]:
    return [run(*args)]


def _complete(say: Callable[[str], None], name: str, rate: float, measure_runs: Any,
              *args: Any) -> list[Run]:
    """Measure; repeat (up to twice) when a cmd went missing, which would shift the matching."""
    for _attempt in range(3):
        runs: list[Run] = measure_runs(*args)
        if all(len(r.received) == len(r.sent) for r in runs):
            break
        say(f'  {name} {rate:g} Hz: sent {[len(r.sent) for r in runs]}, answered '
            f'{[len(r.received) for r in runs]}; repeating')
    return runs


@dataclass(frozen=True)
class Options:
    """What to measure: rates, seconds and rounds per run, placements, scenarios, executors."""

    rates: tuple[float, ...] = (100.0, 1000.0)
    #: measured seconds per run (at least 300 states)
    seconds: float = 2.0
    #: runs per node, alternating relay and supervisor
    rounds: int = 2
    placements: tuple[str, ...] = tuple(PLACEMENTS)
    scenarios: tuple[str, ...] = ('safe', 'recovering')
    executors: tuple[str, ...] = tuple(EXECUTORS)
    #: also time the state callbacks themselves (:func:`handler_cost`)
    handler: bool = True


@dataclass(frozen=True)
class Report:
    """The measured runs, the callback costs, and where they were measured."""

    results: tuple[Result, ...]
    handler: tuple[tuple[str, str, float, float], ...]
    rmw: str
    domain_id: str
    load: tuple[float, float, float]
    cores: int | None

    def to_text(self) -> str:
        """Return the report: the environment, the latency table, the callback costs."""
        load = self.load
        lines = [f'\nrmw: {self.rmw}, ROS_DOMAIN_ID {self.domain_id}, discovery LOCALHOST',
                 f'load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on '
                 f'{self.cores} cores', table(list(self.results))]
        if self.handler:
            lines.append('\nstate callback cost, publish included, no DDS delivery (5000 calls):')
            lines.append('| node | scenario | median us | p99 us |\n|---|---|---|---|')
            for kind, scenario, med, p99 in self.handler:
                lines.append(f'| {kind} | {scenario} | {med:.1f} | {p99:.1f} |')
        return '\n'.join(lines)

    def to_json(self) -> str:
        """Return the results and callback costs as JSON (``--json``)."""
        return json.dumps({'latency': [asdict(r) for r in self.results],
                           'handler': [list(c) for c in self.handler]}, indent=2)


def run(options: Options, echo: Callable[[str], None] | None = None) -> Report:
    """Measure every executor, placement, rate and node of ``options``; return the report.

    Keeps DDS on loopback in a private domain (``SELFSTAB_BENCH_DOMAIN_ID`` if set). ``echo``
    receives a line per measured node as soon as it is summarized (and per repeated run).
    """
    say = echo or (lambda line: None)
    _isolate_network()
    results: list[Result] = []
    from selfstab_ros.testing import maze_like_model
    with tempfile.TemporaryDirectory() as tmp:
        model_path = maze_like_model(Path(tmp) / 'bench_grid.npz')
        for kind_of_executor in options.executors:
            os.environ['SELFSTAB_BENCH_EXECUTOR'] = kind_of_executor
            for placement in options.placements:
                name = f'{PLACEMENTS[placement]}, {EXECUTORS[kind_of_executor]}'
                for rate in options.rates:
                    count = max(300, int(options.seconds * rate))
                    kinds = [('relay', 'safe')] + [('supervisor', s) for s in options.scenarios]
                    raw: dict[tuple[str, str], list[Run]] = {k: [] for k in kinds}
                    # Alternate the nodes round by round so a change in machine load hits all.
                    for _ in range(options.rounds):
                        if placement == 'parallel':
                            # Two nodes at a time: relay and the supervisor passing through. (Three
                            # processes at 1 kHz plus the probe saturate two cores by themselves.)
                            pair = kinds[:2]
                            runs = _complete(say, name, rate, run_cross_processes, pair, rate,
                                             count, model_path)
                            for k, r in zip(pair, runs):
                                raw[k].append(r)
                            continue
                        run_one = run_same_process if placement == 'same' else run_cross_process
                        for kind, scenario in kinds:
                            raw[(kind, scenario)].append(_complete(
                                say, name, rate, _single, run_one, kind, scenario, rate, count,
                                model_path)[0])
                    for (kind, scenario), runs in raw.items():
                        if not runs:
                            continue
                        result = summarize(kind, scenario, name, rate, runs)
                        say(f'  {kind} {scenario} {name} {rate:g} Hz: median '
                            f'{result.median_us:.0f} us, p99 {result.p99_us:.0f} us, missed '
                            f'{result.missed}')
                        results.append(result)
        costs = handler_cost(model_path) if options.handler else []
    from rclpy.utilities import get_rmw_implementation_identifier
    return Report(tuple(results), tuple(costs), get_rmw_implementation_identifier(),
                  os.environ['ROS_DOMAIN_ID'], os.getloadavg(), os.cpu_count())


if __name__ == '__main__':  # the relay child of _start_child, not a command
    sys.exit(relay_main(sys.argv[1:]))
