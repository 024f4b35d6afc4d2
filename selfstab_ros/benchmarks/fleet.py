"""``selfstab bench fleet``: N robots at 50 Hz, one fleet process against one process per robot.

For each N the same run measures, one after the other on the same machine:

* ``fleet``: one ``fleet`` process hosting N supervisors (``fleet_executor``, default events)
  on their defaults, so on the fast path (raw CDR in, pre-serialized cmd out);
* ``fleet_msg``: the same with ``fast_path: disabled`` (the message path: rclpy message objects);
* ``fleet_be``: the same with ``best_effort`` state and cmd topics (``qos.state.reliability``,
  ``qos.cmd.reliability``), and the load generator's cmd subscriptions best effort to match:
  what the QoS docs/fleet.md advises at control rate costs against the reliable default;
* ``fleets``: the N robots split over ``--fleet-processes`` fleet processes (default: one per
  core), so the supervision of many robots can use every core;
* ``processes``: N supervisor processes (``python -m selfstab_ros.ros.supervisor_node``), up to
  ``--max-processes``;
* ``relay``: one process of N bare relays (subscribe state, publish a preallocated Int32) on
  the EventsExecutor: what DDS and the load generator alone cost, the floor of the others;
* ``fleet_base`` (only with ``--base-tree``): the ``fleet`` set-up run from another source tree
  (e.g. ``git archive`` of an earlier commit), so old and new code are measured in one run;
* ``relay_raw``: ``relay`` on serialized bytes in and out (no message objects), the floor of a
  fast-path supervisor;
* ``fleet_bare``: the ``fleet`` process with every robot's state answered by relaying the bytes
  of its latest nominal, and its watchdog tick doing nothing: N supervisor nodes with their
  topics, services, timers and diagnostics, without the decision. With ``relay_raw`` and
  ``fleet`` it splits the fleet's cost per state into the DDS and executor floor, hosting the
  nodes, and the supervision itself (docs/fleet.md).

Every robot runs ``trigger: state`` on the grid model (one cmd per state). The load generator
is sharded over processes (``--robots-per-shard``); each shard publishes its robots' states
on an absolute 50 Hz schedule (shards phase-shifted), in one thread with its own EventsExecutor,
and times each cmd against its state (the i-th cmd of a robot answers its i-th state; warm-up
cmds carry another value). It reports its own capacity: the share of states it published
more than 2 ms behind schedule, and its CPU. Latency is state publish to cmd arrival; a period
is missed when the cmd came more than 20 ms after its state, or never. CPU per robot is the
process CPU time of the processes under test over the measured window, per robot, in % of a
core (from /proc). Results: a table, ``--csv`` and ``--png`` (the cost curve against N).
With ``--profile DIR`` each fleet process is sampled by py-spy during its measured window
(``DIR/<mode>_<N>.txt``, its summary printed). DDS stays on loopback in a ROS domain of its
own (``SELFSTAB_BENCH_DOMAIN_ID``, else ``SELFSTAB_TEST_DOMAIN_ID``, else one from the
process id).
"""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.benchmarks import reference_loop_us

DEPTH = 1000  # state and cmd queues: a stall delays messages rather than dropping them
PERIOD_LIMIT_MS = 20.0
LATE_PUBLISH_NS = 2_000_000
MODES = ('fleet', 'fleet_msg', 'fleets', 'processes', 'relay', 'fleet_base', 'relay_raw',
         'fleet_bare', 'fleet_be')
#: what a run measures unless told (``fleet_base`` needs a source tree to run; ``relay_raw``
#: and ``fleet_bare`` split the fleet's cost, ``fleet_be`` prices the QoS; module docstring)
DEFAULT_MODES = MODES[:5]
STATE = (8.0, 8.0)  # safe: the supervisor passes the nominal through


def _isolate_network() -> None:
    """Keep DDS discovery on loopback in a domain of our own (before rclpy.init).

    ``SELFSTAB_BENCH_DOMAIN_ID``, else the test suite's ``SELFSTAB_TEST_DOMAIN_ID`` (so a
    benchmark run by the tests stays in the tester's domain), else one from the process id.
    """
    from selfstab_ros.ros.network import BENCH_DOMAIN_ENV, confine
    confine(env=BENCH_DOMAIN_ENV)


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


def _die_with_parent() -> Callable[[], None] | None:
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


def _popen(cmd: list[str], source: str = '') -> subprocess.Popen[bytes]:
    env = dict(os.environ)
    if source:  # the package from another tree: first on the path, and the working directory
        # (``python -m``/``-c`` put the working directory before PYTHONPATH)
        source = str(Path(source).resolve())
        env['PYTHONPATH'] = os.pathsep.join(p for p in (source, env.get('PYTHONPATH', '')) if p)
    return subprocess.Popen(cmd, env=env, cwd=source or None, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent())


def start_targets(mode: str, robots: Sequence[str], model: Path, tmp: Path,
                  executor: str, fleet_processes: int = 1,
                  base_tree: str = '') -> list[subprocess.Popen[bytes]]:
    """Start the processes under test for ``mode`` (``fleet_base``: from ``base_tree``)."""
    py = sys.executable
    if mode == 'fleet_bare':
        path = tmp / 'fleet_bare.yaml'
        path.write_text(fleet_yaml(model, robots, executor))
        return [_popen([py, '-m', 'selfstab_ros.benchmarks.fleet',
                        json.dumps({'child': 'fleet_bare', 'params': str(path)})])]
    if mode in ('fleet', 'fleet_msg', 'fleets', 'fleet_base', 'fleet_be'):
        if mode == 'fleet_base' and not base_tree:
            raise ValueError('fleet_base needs a base tree (--base-tree)')
        k = max(1, min(fleet_processes, len(robots))) if mode == 'fleets' else 1
        fast_path = 'disabled' if mode == 'fleet_msg' else 'auto'
        procs = []
        for j in range(k):
            path = tmp / f'fleet_{j}.yaml'
            path.write_text(fleet_yaml(model, robots[j::k], executor, fast_path,
                                       best_effort=mode == 'fleet_be'))
            procs.append(_popen([py, '-m', 'selfstab_ros.ros.fleet', '--ros-args',
                                 '--params-file', str(path)],
                                base_tree if mode == 'fleet_base' else ''))
        return procs
    if mode in ('relay', 'relay_raw'):
        return [_popen([py, '-m', 'selfstab_ros.benchmarks.fleet', json.dumps(
            {'child': 'relay', 'robots': list(robots), 'raw': mode == 'relay_raw'})])]
    path = tmp / 'supervisor.yaml'
    path.write_text(supervisor_yaml(model, executor))
    return [_popen([py, '-m', 'selfstab_ros.ros.supervisor_node', '--ros-args', '--params-file',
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


# --- profiles ------------------------------------------------------------------------------

#: the modes whose (first) process is profiled with ``--profile``
PROFILED = ('fleet', 'fleet_msg', 'fleets', 'fleet_base', 'fleet_be')


def start_profile(directory: str, mode: str, n: int, pid: int,
                  seconds: float) -> subprocess.Popen[bytes] | None:
    """Sample ``pid`` with py-spy for ``seconds`` into ``directory/<mode>_<n>.txt``.

    Nothing when ``directory`` is empty or the mode is not a fleet's. py-spy (``pip install
    py-spy``) samples the Python threads only, 100 times a second without stopping the
    process (``--nonblocking``), so time in C (DDS, rclpy's executor) shows as the innermost
    Python frame that called it.

    Raises:
        RuntimeError: when py-spy is not installed.

    """
    if not directory or mode not in PROFILED:
        return None
    exe = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
    if not Path(exe).is_file():
        raise RuntimeError('--profile needs py-spy: pip install py-spy')
    out = Path(directory) / f'{mode}_{n}.txt'
    out.parent.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([exe, 'record', '-p', str(pid), '-r', '100', '-d',
                             str(max(1, int(seconds))), '-f', 'raw', '--nonblocking', '-o',
                             str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def profile_summary(path: Path, top: int = 12) -> str:
    """Return the top functions of a py-spy raw profile: self and inclusive share of samples.

    Frames are named ``function (file)`` without line numbers, so a function's samples add up.
    """
    own: dict[str, int] = {}
    inside: dict[str, int] = {}
    total = 0
    for line in path.read_text(encoding='utf-8').splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        total += n
        frames = [_frame_name(f) for f in stack.split(';')]
        own[frames[-1]] = own.get(frames[-1], 0) + n
        for f in set(frames):
            inside[f] = inside.get(f, 0) + n
    if not total:
        return f'{path}: no samples'
    rows = [f'{path}: {total} samples; self % | inclusive % | function']
    for name, n in sorted(own.items(), key=lambda kv: -kv[1])[:top]:
        rows.append(f'  {100 * n / total:5.1f} | {100 * inside[name] / total:5.1f} | {name}')
    return '\n'.join(rows)


def _frame_name(frame: str) -> str:
    """``f (/a/b/pkg/mod.py:12)`` -> ``f (pkg/mod.py)``."""
    name, _, where = frame.partition(' (')
    where = where.rstrip(')').rsplit(':', 1)[0]
    parts = where.split('/')
    return f'{name} ({"/".join(parts[-2:])})' if where else name


# --- the load generator (one shard) --------------------------------------------------------


def shard_main(robots: Sequence[str], first_index: int, rate_hz: float, seconds: float,
               phase: float, cmd_best_effort: bool = False) -> int:
    """Drive ``robots`` at ``rate_hz``: discovery and warm-up, 'ready', wait for 'go', measure.

    Prints one JSON line: per robot the publish and cmd arrival times, and the late publishes.
    ``cmd_best_effort``: subscribe the cmds best effort (a best-effort cmd publisher matches
    no reliable subscription).
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray, Int32
    rclpy.init()
    node = Node(f'bench_shard_{first_index}')
    executor = EventsExecutor()
    executor.add_node(node)
    n = len(robots)
    measured = [(first_index + k) % 4 for k in range(n)]
    warm = [(v + 1) % 4 for v in measured]
    states = [node.create_publisher(Float64MultiArray, f'/{ns}/state', DEPTH) for ns in robots]
    nominals = [node.create_publisher(Int32, f'/{ns}/nominal_cmd', 10) for ns in robots]
    arrivals: list[list[int]] = [[] for _ in robots]
    values: list[list[int]] = [[] for _ in robots]

    def on_cmd(k: int) -> Any:
        def callback(msg: Any) -> None:
            arrivals[k].append(time.perf_counter_ns())
            values[k].append(msg.data)
        return callback

    cmd_qos = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT
                         if cmd_best_effort else ReliabilityPolicy.RELIABLE)
    for k, ns in enumerate(robots):
        node.create_subscription(Int32, f'/{ns}/cmd', on_cmd(k), cmd_qos)
    msg = Float64MultiArray(data=list(STATE))

    def spin_for(sec: float) -> None:
        end = time.monotonic() + sec
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        deadline = time.monotonic() + 120.0 + n
        while not all(states[k].get_subscription_count() > 0 and nominals[k]
                      .get_subscription_count() > 0 and node.count_publishers(f'/{ns}/cmd') > 0
                      for k, ns in enumerate(robots)):
            if time.monotonic() > deadline:
                raise RuntimeError('discovery timed out')
            spin_for(0.1)
        for k in range(n):
            nominals[k].publish(Int32(data=warm[k]))
        while not all(v and v[-1] == warm[k] for k, v in enumerate(values)):
            if time.monotonic() > deadline:
                raise RuntimeError('warm-up timed out')
            for k in range(n):
                nominals[k].publish(Int32(data=warm[k]))
                states[k].publish(msg)
            spin_for(0.1)
        for k in range(n):
            nominals[k].publish(Int32(data=measured[k]))
        spin_for(1.0)
        print('ready', flush=True)
        sys.stdin.readline()  # 'go'
        spin_for(0.5)  # the parent's CPU sample and the other shards' go
        for k in range(n):
            arrivals[k].clear()
            values[k].clear()
        period = int(1e9 / rate_hz)
        count = int(seconds * rate_hz)
        start = time.perf_counter_ns() + int(phase * period) + 10_000_000
        sent: list[list[int]] = [[] for _ in robots]
        late = 0
        for i in range(count):
            due = start + i * period
            while True:
                wait = due - time.perf_counter_ns()
                if wait <= 0:
                    break
                # spin_once's timeout overshoots by a millisecond or more: sleep the last 2 ms
                if wait > 3_000_000:
                    executor.spin_once(timeout_sec=(wait - 2_000_000) / 1e9)
                else:
                    time.sleep(wait / 1e9)
            if time.perf_counter_ns() - due > LATE_PUBLISH_NS:
                late += 1
            for k in range(n):
                sent[k].append(time.perf_counter_ns())
                states[k].publish(msg)
        spin_for(1.0)
        out = {'robots': list(robots), 'late': late, 'periods': count,
               'sent': sent, 'arrivals': [[t for t, v in zip(arrivals[k], values[k])
                                           if v == measured[k]] for k in range(n)],
               'stray': [sum(v != measured[k] for v in values[k]) for k in range(n)]}
        print(json.dumps(out), flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --- one point -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """One measured (mode, N)."""

    mode: str
    robots: int
    rate_hz: float
    seconds: float
    sent: int
    answered: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    missed_share: float
    cpu_per_robot_pct: float
    cpu_total_pct: float
    generator_shards: int
    generator_cpu_pct: float
    generator_late_share: float
    load_1min: float
    #: CPU of the processes under test per state answered, in us: what a state costs, which
    #: (unlike CPU per robot) stays meaningful when the machine is overloaded
    cpu_us_per_state: float = math.nan


def measure_point(mode: str, n: int, args: Options, model: Path,
                  tmp: Path) -> Point:
    """Start the processes under test and the shards, measure, stop everything."""
    robots = [f'{mode}{n}_{i}' for i in range(n)]
    targets = start_targets(mode, robots, model, tmp, args.executor,
                            getattr(args, 'fleet_processes', 1), getattr(args, 'base_tree', ''))
    shards: list[subprocess.Popen[str]] = []
    per = args.robots_per_shard
    groups = [robots[i:i + per] for i in range(0, n, per)]
    try:
        for s, group in enumerate(groups):
            shards.append(subprocess.Popen(
                [sys.executable, '-m', 'selfstab_ros.benchmarks.fleet', json.dumps(
                    {'child': 'shard', 'robots': group, 'first_index': s * per,
                     'rate': args.rate, 'seconds': args.seconds, 'phase': s / len(groups),
                     'cmd_best_effort': mode == 'fleet_be'})],
                env=dict(os.environ), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, text=True, preexec_fn=_die_with_parent()))
        for shard in shards:
            line = shard.stdout.readline() if shard.stdout else ''
            if line.strip() != 'ready':
                raise RuntimeError(f'{mode} N={n}: a load shard did not get ready')
        target_pids = [p.pid for p in targets]
        shard_pids = [p.pid for p in shards]
        cpu0, gen0, t0 = cpu_seconds(target_pids), cpu_seconds(shard_pids), time.monotonic()
        for shard in shards:
            if shard.stdin is None:
                raise RuntimeError('a load shard has no stdin')
            shard.stdin.write('go\n')
            shard.stdin.flush()
        profiler = start_profile(getattr(args, 'profile_dir', ''), mode, n, targets[0].pid,
                                 0.5 + args.seconds)
        time.sleep(0.5 + args.seconds)
        cpu1, gen1, t1 = cpu_seconds(target_pids), cpu_seconds(shard_pids), time.monotonic()
        if profiler is not None:
            profiler.wait(timeout=60)
        results = []
        for shard in shards:
            out, _ = shard.communicate(timeout=60 + args.seconds)
            results.append(json.loads(out.strip().splitlines()[-1]))
    finally:
        stop_all(shards)
        stop_all(targets)
    lat, missed, sent, answered, late, periods = [], 0, 0, 0, 0, 0
    for r in results:
        late, periods = late + r['late'], periods + r['periods']
        for s, a in zip(r['sent'], r['arrivals']):
            m = min(len(s), len(a))
            d = (np.asarray(a[:m], dtype=np.int64) - np.asarray(s[:m], dtype=np.int64)) / 1e6
            lat.append(d)
            missed += int(np.sum(d > PERIOD_LIMIT_MS)) + len(s) - m
            sent, answered = sent + len(s), answered + len(a)
    all_lat = np.concatenate(lat) if lat else np.empty(0)
    wall = t1 - t0
    cpu_total = 100.0 * (cpu1 - cpu0) / wall
    pct = (lambda q: float(np.percentile(all_lat, q))) if all_lat.size else (lambda q: math.nan)
    return Point(mode, n, args.rate, args.seconds, sent, answered, pct(50), pct(99),
                 float(all_lat.max()) if all_lat.size else math.nan,
                 missed / sent if sent else math.nan, cpu_total / n, cpu_total, len(shards),
                 100.0 * (gen1 - gen0) / wall, late / periods if periods else math.nan,
                 os.getloadavg()[0], 1e6 * (cpu1 - cpu0) / answered if answered else math.nan)


# --- report --------------------------------------------------------------------------------


def table(points: Sequence[Point]) -> str:
    """Return the markdown table of the points."""
    lines = ['| mode | N | p50 ms | p99 ms | max ms | missed | CPU/robot % | CPU total % | '
             'CPU us/state | shards | generator CPU % | generator late | sent/answered | load |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for p in points:
        lines.append(f'| {p.mode} | {p.robots} | {p.p50_ms:.2f} | {p.p99_ms:.2f} | '
                     f'{p.max_ms:.1f} | {100 * p.missed_share:.2f}% | {p.cpu_per_robot_pct:.2f} | '
                     f'{p.cpu_total_pct:.0f} | {p.cpu_us_per_state:.0f} | {p.generator_shards} | '
                     f'{p.generator_cpu_pct:.0f} | '
                     f'{100 * p.generator_late_share:.2f}% | {p.sent}/{p.answered} | '
                     f'{p.load_1min:.1f} |')
    return '\n'.join(lines)


def write_csv(points: Sequence[Point], path: Path) -> None:
    """Write the points as CSV (one row per mode and N)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow([fl.name for fl in fields(Point)])
        for p in points:
            writer.writerow(list(asdict(p).values()))


def read_csv(path: Path) -> list[Point]:
    """Read points back from :func:`write_csv`'s file."""
    kinds = {fl.name: fl.type for fl in fields(Point)}
    with open(path, newline='', encoding='utf-8') as f:
        return [Point(**{k: (v if kinds[k] == 'str' else int(v) if kinds[k] == 'int'
                             else float(v)) for k, v in row.items()})
                for row in csv.DictReader(f)]


def plot(points: Sequence[Point], path: Path) -> None:
    """Draw p99 latency, missed periods and CPU per robot against N for each mode.

    A point where most periods were missed is drawn as an x: the processes under test could
    not keep up, so their CPU is what the machine gave them, not what the load needed.
    """
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    panels = (('p99_ms', 'p99 state-to-cmd latency (ms)', PERIOD_LIMIT_MS),
              ('missed_share', 'missed periods (share)', 0.001),
              ('cpu_per_robot_pct', 'CPU per robot (% of a core)', 0.5))
    for ax, (key, label, goal) in zip(axes, panels):
        for mode in MODES:
            rows = sorted((p for p in points if p.mode == mode), key=lambda p: p.robots)
            if not rows:
                continue
            xs = [p.robots for p in rows]
            ys = [max(getattr(p, key), 1e-5) for p in rows]
            line, = ax.plot(xs, ys, marker='o', label=mode)
            over = [(x, y) for x, y, p in zip(xs, ys, rows) if p.missed_share > 0.5]
            if over:
                ax.plot(*zip(*over), linestyle='none', marker='x', markersize=11,
                        color='black')
        ax.axhline(goal, color='grey', linestyle='--', linewidth=1, label='goal')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('robots (N)')
        ax.set_title(label, fontsize=10)
        ax.grid(True, which='both', alpha=0.3)
    axes[0].legend(fontsize=8)
    rate = points[0].rate_hz if points else 50.0
    fig.suptitle(f'supervisors at {rate:g} Hz each on {os.cpu_count()} shared cores: fleet '
                 'process(es) vs one process per robot (x: overloaded; 0 drawn at 1e-5)',
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


@dataclass(frozen=True)
class Options:
    """What to measure: fleet sizes N and modes, the rate and seconds per point, the processes."""

    robots: tuple[int, ...] = (1, 10, 50, 100, 200)
    modes: tuple[str, ...] = DEFAULT_MODES
    #: states per second per robot
    rate: float = 50.0
    #: measured seconds per point
    seconds: float = 10.0
    #: largest N run as one process per robot (each costs a Python interpreter and an executor)
    max_processes: int = 10
    #: fleet processes of the fleets mode (default: one per core)
    fleet_processes: int = os.cpu_count() or 1
    #: robots per load-generator process
    robots_per_shard: int = 25
    #: executor of the processes under test: events or single_threaded
    executor: str = 'events'
    #: source tree of the ``fleet_base`` mode (the package there is imported first)
    base_tree: str = ''
    #: where py-spy profiles of the fleet processes go ('' for none)
    profile_dir: str = ''


@dataclass(frozen=True)
class Report:
    """The measured points and where they were measured."""

    points: tuple[Point, ...]
    rate: float
    seconds: float
    domain_id: str
    load: tuple[float, float, float]
    cores: int | None
    took_s: float
    #: the host's speed at the start and the end of the run (``reference_loop_us``)
    reference_us: tuple[float, float] = (math.nan, math.nan)

    def to_text(self) -> str:
        """Return the conditions of the run, then the table of the points."""
        load = self.load
        start, end = self.reference_us
        return (f'\n{self.rate:g} Hz per robot, {self.seconds:g} s per point, ROS_DOMAIN_ID '
                f'{self.domain_id}, discovery LOCALHOST; load average at the end '
                f'{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {self.cores} cores; the run took '
                f'{self.took_s:.0f} s; host speed: a reference Python loop (sum(range(1000))) '
                f'took {start:.1f} us at the start, {end:.1f} us at the end (a slow core shows '
                'there, a contended host may not: compare days by relay_raw)\n'
                + table(self.points))


def run(options: Options, echo: Callable[[str], None] | None = None) -> Report:
    """Measure every N and mode of ``options`` (DDS on loopback, a domain of its own).

    ``echo`` receives a line per point as soon as it is measured, skipped or failed; a point
    that fails (a timeout, a shard that did not get ready) is reported and left out.
    """
    say = echo or (lambda line: None)
    _isolate_network()
    from selfstab_ros.testing import maze_like_model
    points: list[Point] = []
    started = time.monotonic()
    reference_start = reference_loop_us()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        model = maze_like_model(tmp / 'grid.npz')
        for n in options.robots:
            for mode in options.modes:
                if mode == 'fleet_base' and not options.base_tree:
                    say(f'  fleet_base N={n}: skipped (no --base-tree)')
                    continue
                if mode == 'processes' and n > options.max_processes:
                    say(f'  processes N={n}: skipped (over --max-processes '
                        f'{options.max_processes})')
                    continue
                try:
                    point = measure_point(mode, n, options, model, tmp)
                except (RuntimeError, subprocess.TimeoutExpired, ValueError) as exc:
                    say(f'  {mode} N={n}: failed: {exc}')
                    continue
                points.append(point)
                say(f'  {mode} N={n}: p50 {point.p50_ms:.2f} ms, p99 {point.p99_ms:.2f} ms, '
                    f'missed {100 * point.missed_share:.2f}%, CPU/robot '
                    f'{point.cpu_per_robot_pct:.2f}%, CPU/state {point.cpu_us_per_state:.0f} '
                    f'us, generator late '
                    f'{100 * point.generator_late_share:.2f}%')
                profile = Path(options.profile_dir) / f'{mode}_{n}.txt'
                if options.profile_dir and mode in PROFILED and profile.is_file():
                    say(profile_summary(profile))
    return Report(tuple(points), options.rate, options.seconds, os.environ['ROS_DOMAIN_ID'],
                  os.getloadavg(), os.cpu_count(), time.monotonic() - started,
                  (reference_start, reference_loop_us()))


def _child(spec: dict[str, Any]) -> int:
    """Run the child process ``spec`` names: a load shard or the relays (JSON from argv)."""
    if spec['child'] == 'shard':
        return shard_main(spec['robots'], spec['first_index'], spec['rate'], spec['seconds'],
                          spec['phase'], bool(spec.get('cmd_best_effort', False)))
    if spec['child'] == 'fleet_bare':
        return bare_fleet_main(spec['params'])
    return relay_fleet_main(spec['robots'], bool(spec.get('raw', False)))


if __name__ == '__main__':  # the children of start_targets and measure_point, not a command
    sys.exit(_child(json.loads(sys.argv[1])))
