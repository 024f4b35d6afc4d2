"""One ``bench fleet`` point: the load generator's shards drive the processes under test.

Each shard publishes its robots' states on an absolute schedule, in one thread with its own
EventsExecutor, and times each cmd against its state (:func:`shard_main`, a child process);
:func:`measure_point` starts the processes under test and the shards, measures one window and
turns the shards' times and /proc's CPU into a ``fleet_report.Point``.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.benchmarks.fleet_processes import (
    CHILDREN,
    DEPTH,
    cpu_seconds,
    die_with_parent,
    start_targets,
    stop_all,
)
from selfstab_ros.benchmarks.fleet_profile import start_profile
from selfstab_ros.benchmarks.fleet_report import PERIOD_LIMIT_MS, Point

#: a state published later than this after its due time counts as a late publish
LATE_PUBLISH_NS = 2_000_000
#: the state every robot gets: safe, so the supervisor passes the nominal through
STATE = (8.0, 8.0)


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


@dataclass(frozen=True)
class Load:
    """How a point is driven: states per second per robot, measured seconds, the processes.

    ``executor``: of the processes under test; ``fleet_processes``: of the ``fleets`` mode;
    ``robots_per_shard``: robots per load-generator process; ``profile_dir``: where py-spy
    profiles of the fleet processes go ('' for none).
    """

    rate: float = 50.0
    seconds: float = 10.0
    executor: str = 'events'
    fleet_processes: int = 1
    robots_per_shard: int = 25
    profile_dir: str = ''


def measure_point(mode: str, n: int, load: Load, model: Path, tmp: Path) -> Point:
    """Start the processes under test and the shards, measure, stop everything."""
    robots = [f'{mode}{n}_{i}' for i in range(n)]
    targets = start_targets(mode, robots, model, tmp, load.executor, load.fleet_processes)
    shards: list[subprocess.Popen[str]] = []
    per = load.robots_per_shard
    groups = [robots[i:i + per] for i in range(0, n, per)]
    try:
        for s, group in enumerate(groups):
            shards.append(subprocess.Popen(
                [sys.executable, '-m', CHILDREN, json.dumps(
                    {'child': 'shard', 'robots': group, 'first_index': s * per,
                     'rate': load.rate, 'seconds': load.seconds, 'phase': s / len(groups),
                     'cmd_best_effort': mode == 'fleet_be'})],
                env=dict(os.environ), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, text=True, preexec_fn=die_with_parent()))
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
        profiler = start_profile(load.profile_dir, mode, n, targets[0].pid,
                                 0.5 + load.seconds)
        time.sleep(0.5 + load.seconds)
        cpu1, gen1, t1 = cpu_seconds(target_pids), cpu_seconds(shard_pids), time.monotonic()
        if profiler is not None:
            profiler.wait(timeout=60)
        results = []
        for shard in shards:
            out, _ = shard.communicate(timeout=60 + load.seconds)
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
    return Point(mode, n, load.rate, load.seconds, sent, answered, pct(50), pct(99),
                 float(all_lat.max()) if all_lat.size else math.nan,
                 missed / sent if sent else math.nan, cpu_total / n, cpu_total, len(shards),
                 100.0 * (gen1 - gen0) / wall, late / periods if periods else math.nan,
                 os.getloadavg()[0], 1e6 * (cpu1 - cpu0) / answered if answered else math.nan)
