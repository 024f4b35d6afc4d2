"""Recorder benchmark: file-writing path, end-to-end ingest, a long zero-drop run, what-if speed.

``selfstab bench recorder [--duration 60]`` measures, in one run:

1. the recorder's per-message path (its real subscription callback: count, write) and its
   MCAP writer alone, against the raw ``mcap`` writer on the same pre-serialized Twist messages;
2. the recorder node's loss-free ingest rate (its SingleThreadedExecutor, draining each
   subscription per callback) against a bare raw subscriber node that only counts, on the
   EventsExecutor and on the SingleThreadedExecutor (same QoS), a publisher process stepping
   the rate up 1 s at a time, two attempts per rate;
3. a run at 1 kHz on each of 4 topics for ``--duration`` seconds: sent vs received vs read back;
4. offline what-if speed in multiples of real time on a synthetic 50 Hz grid run.

It confines DDS to this machine and picks its own ROS domain before rclpy starts.
"""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

LADDER = (5000, 10000, 15000, 20000, 25000, 30000, 35000, 40000, 50000)
ATTEMPTS = 2  # per rate: one scheduling hiccup on 2 shared cores must not decide the result
STEP_SECONDS = 1.0


def _confine_dds() -> None:
    from selfstab_ros.ros.network import BENCH_DOMAIN_ENV, confine
    confine(env=BENCH_DOMAIN_ENV)


# --- (1) file-writing path ---------------------------------------------------------------------

def _twists(n: int) -> list[bytes]:
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message
    out = []
    for i in range(n):
        t = Twist()
        t.linear.x, t.angular.z = float(i), float(-i) * 0.5
        out.append(serialize_message(t))
    return out


def _raw_mcap(path: Path, data: list[bytes], t0: int) -> float:
    from mcap.writer import CompressionType, Writer

    from selfstab_ros.recording.schemas import message_schema
    s = message_schema('geometry_msgs/msg/Twist')
    start = time.perf_counter()
    with open(path, 'wb') as fh:
        w = Writer(fh, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        w.start(profile='ros2', library='bench raw')
        sid = w.register_schema(s.name, 'ros2msg', s.text.encode())
        cid = w.register_channel('/cmd_vel', 'cdr', sid, {'offered_qos_profiles': ''})
        add = w.add_message
        for i, d in enumerate(data):
            t = t0 + i * 10_000
            add(cid, t, d, t)
        w.finish()
    return len(data) / (time.perf_counter() - start)


def _our_writer(path: Path, data: list[bytes], t0: int) -> float:
    from selfstab_ros.recording.writer import McapWriter, WriterConfig
    start = time.perf_counter()
    w = McapWriter(path, WriterConfig(compression='zstd'))
    tid = w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
    write = w.write
    for i, d in enumerate(data):
        t = t0 + i * 10_000
        write(tid, d, t, t)
    w.close()
    return len(data) / (time.perf_counter() - start)


def _recorder_callback(path: Path, data: list[bytes], t0: int) -> float:
    import rclpy
    from rclpy.parameter import Parameter

    from selfstab_ros.ros.recorder import RecorderNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('topics', value=['/cmd_vel']),
            Parameter('types', value=['/cmd_vel=geometry_msgs/msg/Twist']),
            Parameter('status_period', value=0.0), Parameter('drain', value=0)])
        # drain 0: the callback returns after its message instead of asking DDS for more;
        # what remains is the recorder's own per-message path (count, write)
        callback = node._subs['/cmd_vel'].callback  # noqa: SLF001 - the real per-message path
        node._add_channel('/cmd_vel')  # noqa: SLF001 - as at the first message
        start = time.perf_counter()
        for i, d in enumerate(data):
            t = t0 + i * 10_000
            callback(d, {'received_timestamp': t, 'source_timestamp': t})
        node.close()
        rate = len(data) / (time.perf_counter() - start)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return rate


def bench_write_path(n: int, tmp: Path, repeats: int = 3) -> dict[str, float]:
    """Best-of-``repeats`` messages/s: raw mcap writer, our writer, the recorder callback."""
    data = _twists(n)
    t0 = time.time_ns()
    best = {'raw_mcap': 0.0, 'writer': 0.0, 'recorder_callback': 0.0}
    for r in range(repeats):
        best['raw_mcap'] = max(best['raw_mcap'], _raw_mcap(tmp / f'raw{r}.mcap', data, t0))
        best['writer'] = max(best['writer'], _our_writer(tmp / f'ours{r}.mcap', data, t0))
        best['recorder_callback'] = max(best['recorder_callback'],
                                        _recorder_callback(tmp / f'node{r}.mcap', data, t0))
    return best


# --- publisher process (for 2 and 3) ----------------------------------------------------------

def publish(mode: str, *, rates: Sequence[int] = LADDER, step: float = STEP_SECONDS,
            duration: float = 60.0, rate: float = 1000.0) -> dict[str, Any]:
    """Run the benchmark publisher (in a child process): ``ladder`` or ``steady`` mode.

    ``ladder`` publishes ``rate * step`` messages on one topic per rate of ``rates``;
    ``steady`` publishes on 4 topics at ``rate`` for ``duration`` s. Returns what was sent.
    """
    if mode not in ('ladder', 'steady'):
        raise ValueError(f'publisher mode must be ladder or steady, not {mode!r}')
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, Int32, String

    rclpy.init()
    node = Node('recorder_bench_publisher')
    # deep writer history too: a sample dropped in transport under load is retransmitted
    # from it instead of being overwritten, so only the subscriber side is measured
    qos = QoSProfile(depth=10000)
    result: dict[str, Any] = {}
    try:
        if mode == 'ladder':
            pubs = [node.create_publisher(String, f'bench_{k}', qos) for k in range(len(rates))]
            _wait_matched(pubs)
            for k, (step_rate, pub) in enumerate(zip(rates, pubs)):
                n = int(step_rate * step)
                msgs = [serialize_message(String(data=f'{{"seq": {i}, "step": {k}}}'))
                        for i in range(n)]
                result[f'bench_{k}'] = {'rate': step_rate, 'sent': n,
                                        'achieved': _paced(pub.publish, msgs, step_rate)}
                time.sleep(0.6)
        else:
            pubs = [node.create_publisher(Float64MultiArray, 'state', qos),
                    node.create_publisher(Int32, 'nominal_cmd', qos),
                    node.create_publisher(Int32, 'cmd', qos),
                    node.create_publisher(String, 'supervisor_events', qos)]
            _wait_matched(pubs)
            n = int(rate * duration)
            start = time.perf_counter()
            for i in range(n):
                due = start + i / rate
                while time.perf_counter() < due:
                    time.sleep(max(0.0, min(due - time.perf_counter(), 0.0005)))
                s = Float64MultiArray()
                s.data = [float(i), 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
                pubs[0].publish(s)
                pubs[1].publish(Int32(data=i % 4))
                pubs[2].publish(Int32(data=(i + 1) % 4))
                pubs[3].publish(String(data=json.dumps({'seq': i, 'kind': 'bench'})))
            elapsed = time.perf_counter() - start
            result = {t: {'sent': n} for t in ('/state', '/nominal_cmd', '/cmd',
                                                '/supervisor_events')}
            result['_elapsed'] = elapsed
        time.sleep(0.5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return result


def _wait_matched(pubs: list[Any], timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while any(p.get_subscription_count() < 1 for p in pubs) and time.monotonic() < end:
        time.sleep(0.02)
    time.sleep(0.2)


def _paced(publish: Any, msgs: list[bytes], rate: float) -> float:
    n = len(msgs)
    start = time.perf_counter()
    i = 0
    while i < n:
        due = min(int((time.perf_counter() - start) * rate) + 1, n)
        while i < due:
            publish(msgs[i])
            i += 1
    return n / (time.perf_counter() - start)


def _spawn_publisher(mode: str, **options: Any) -> subprocess.Popen[str]:
    """Start :func:`publish` in a child process; its last stdout line is the JSON result."""
    return subprocess.Popen(
        [sys.executable, '-m', 'selfstab_ros.benchmarks.recorder',
         json.dumps({'mode': mode, **options})],
        stdout=subprocess.PIPE, text=True, env=dict(os.environ))


def _spin_until_exit(executor: Any, proc: subprocess.Popen[str], drain: float = 1.0) -> str:
    while proc.poll() is None:
        executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + drain
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    out = proc.stdout.read() if proc.stdout else ''
    return out.strip().splitlines()[-1] if out.strip() else '{}'


# --- (2) end-to-end ingest ---------------------------------------------------------------------

def _make(kind: str, context: Any) -> Any:
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def ladder(subscriber: str, executor_kind: str, tmp: Path, rates: Sequence[int] = LADDER,
           attempts: int = ATTEMPTS) -> list[dict[str, Any]]:
    """Step the publish rate; return per-step sent/received for one subscriber configuration."""
    rates = [r for r in rates for _ in range(attempts)]
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    from selfstab_ros.ros.recorder import DEFAULT_QOS_DEPTH, RecorderNode
    topics = [f'bench_{k}' for k in range(len(rates))]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    counts = {t: 0 for t in topics}
    try:
        if subscriber == 'recorder':
            node: Any = RecorderNode(context=ctx, parameter_overrides=[
                Parameter('output', value=str(tmp / f'ladder_{executor_kind}.mcap')),
                Parameter('topics', value=topics),
                Parameter('types', value=[f'{t}=std_msgs/msg/String' for t in topics]),
                Parameter('status_period', value=0.0)])
        else:
            node = Node('bare_raw_subscriber', context=ctx)
            for t in topics:
                def cb(data: bytes, t: str = t) -> None:
                    counts[t] += 1
                node.create_subscription(String, t, cb, QoSProfile(depth=DEFAULT_QOS_DEPTH),
                                         raw=True)
        executor = _make(executor_kind, ctx)
        executor.add_node(node)
        proc = _spawn_publisher('ladder', rates=list(rates))
        sent = json.loads(_spin_until_exit(executor, proc))
        if subscriber == 'recorder':
            summary = node.close()
            counts = {s.topic.lstrip('/'): s.written for s in summary.topics}
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    rows = []
    for t in topics:
        info = sent.get(t, {})
        rows.append({'rate': info.get('rate'), 'sent': info.get('sent', 0),
                     'achieved': info.get('achieved', 0.0), 'received': counts.get(t, 0)})
    return rows


def loss_free_rate(rows: list[dict[str, Any]]) -> float:
    """Highest rate at which some attempt lost nothing, below the first rate where all lost.

    The rate of a step is what the publisher achieved (it can fall short of the target).
    """
    by_rate: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by_rate.setdefault(int(r['rate'] or 0), []).append(r)
    best = 0.0
    for rate in sorted(by_rate):
        clean = [r for r in by_rate[rate] if r['sent'] and r['received'] >= r['sent']]
        if not clean:
            break
        best = max(best, max(float(r['achieved']) for r in clean))
    return best


# --- (3) long run ------------------------------------------------------------------------------

def steady(duration: float, tmp: Path) -> dict[str, Any]:
    """Record 4 topics at 1 kHz for ``duration`` s; compare sent, received, read back."""
    import rclpy
    from rclpy.parameter import Parameter

    from selfstab_ros.recording.reader import Recording
    from selfstab_ros.ros.recorder import RecorderNode
    path = tmp / 'steady.mcap'
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(path)),
            Parameter('topics', value=['state', 'nominal_cmd', 'cmd', 'supervisor_events']),
            Parameter('types', value=['state=std_msgs/msg/Float64MultiArray',
                                      'nominal_cmd=std_msgs/msg/Int32', 'cmd=std_msgs/msg/Int32',
                                      'supervisor_events=std_msgs/msg/String']),
            Parameter('status_period', value=0.0)])
        executor = _make('single', ctx)
        executor.add_node(node)
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        proc = _spawn_publisher('steady', duration=duration)
        sent = json.loads(_spin_until_exit(executor, proc))
        summary = node.close()
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    rec = Recording(path)
    read_back = dict(rec.report.per_topic)
    topics = {}
    for s in summary.topics:
        topics[s.topic] = {'sent': sent.get(s.topic, {}).get('sent'), 'received': s.received,
                           'written': s.written, 'read_back': read_back.get(s.topic, 0)}
    drops = sum(max((v['sent'] or 0) - v['read_back'], 0) for v in topics.values())
    return {'duration': duration, 'publish_elapsed': sent.get('_elapsed'), 'topics': topics,
            'drops': drops, 'recorder_reported_dropped': summary.dropped,
            'file_bytes': path.stat().st_size, 'complete': rec.report.complete,
            'max_rss_growth_mb': (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0)
            / 1024.0}


# --- (4) what-if -------------------------------------------------------------------------------

def whatif_speed(tmp: Path, seconds: float = 120.0, rate: float = 50.0) -> dict[str, Any]:
    """Multiples of real time of the offline what-if over a synthetic recorded grid run."""
    from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if
    from selfstab_ros.testing.synthetic import grid_model, write_grid_run
    model_path = grid_model(tmp / 'grid_model.npz')
    run = write_grid_run(tmp / 'grid_run.mcap', seconds=seconds, rate=rate, seed=1)
    start = time.perf_counter()
    result = run_what_if(run, model_path, WhatIfConfig(), png=None)
    elapsed = time.perf_counter() - start
    start = time.perf_counter()
    run_what_if(run, model_path, WhatIfConfig(), png=tmp / 'timeline.png')
    with_png = time.perf_counter() - start
    return {'recorded_seconds': seconds, 'rate_hz': rate, 'states': result.steps,
            'elapsed': elapsed, 'x_real_time': seconds / elapsed,
            'x_real_time_with_png': seconds / with_png,
            'us_per_state': elapsed / max(result.steps, 1) * 1e6}


# --- the whole run -----------------------------------------------------------------------------

@dataclass(frozen=True)
class RecorderBench:
    """The benchmark's table (markdown lines), its raw results, and whether the targets held."""

    lines: list[str]
    results: dict[str, Any]
    ok: bool


def run_benchmark(duration: float = 60.0, messages: int = 200_000,
                  skip: Collection[str] = ()) -> RecorderBench:
    """Run the parts not in ``skip`` (write, ingest, steady, whatif); see the module."""
    _confine_dds()
    results: dict[str, Any] = {}
    ok = True
    with tempfile.TemporaryDirectory(prefix='selfstab_bench_rec_') as d:
        tmp = Path(d)
        lines = ['| measurement | result | target |', '|---|---|---|']
        if 'write' not in skip:
            w = bench_write_path(messages, tmp)
            results['write'] = w
            r1 = w['recorder_callback'] / w['raw_mcap']
            ok &= r1 >= 0.8
            lines += [
                f'| raw mcap writer, {messages} Twist | {w["raw_mcap"]:,.0f} msg/s | |',
                f'| our MCAP writer | {w["writer"]:,.0f} msg/s '
                f'({w["writer"] / w["raw_mcap"]:.2f}x) | |',
                f'| recorder callback (count + write) | {w["recorder_callback"]:,.0f} '
                f'msg/s ({r1:.2f}x raw) | >= 0.8x |']
        if 'ingest' not in skip:
            bare = ladder('bare', 'events', tmp)
            single = ladder('bare', 'single', tmp)
            rec = ladder('recorder', 'single', tmp)
            results['ingest'] = {'bare_events': bare, 'bare_single': single,
                                 'recorder_single': rec}
            fb, fs, fr = loss_free_rate(bare), loss_free_rate(single), loss_free_rate(rec)
            r2 = fr / max(fb, fs) if max(fb, fs) else 0.0
            ok &= r2 >= 0.8
            lines += [
                f'| bare raw subscriber, EventsExecutor, loss-free | {fb:,.0f} msg/s | |',
                f'| bare raw subscriber, SingleThreadedExecutor, loss-free | {fs:,.0f} msg/s | |',
                f'| recorder node (SingleThreadedExecutor, drain), loss-free | {fr:,.0f} msg/s '
                f'({r2:.2f}x the better bare) | >= 0.8x |']
        if 'steady' not in skip:
            s = steady(duration, tmp)
            results['steady'] = s
            ok &= s['drops'] == 0 and s['recorder_reported_dropped'] == 0
            total = sum(v['sent'] or 0 for v in s['topics'].values())
            lines.append(
                f'| {duration:g} s at 1 kHz x 4 topics | {total:,} sent, {s["drops"]} '
                f'dropped (recorder reports {s["recorder_reported_dropped"]}), '
                f'{s["file_bytes"] / 1e6:.1f} MB, max RSS +{s["max_rss_growth_mb"]:.0f} MB '
                '| 0 drops |')
        if 'whatif' not in skip:
            wi = whatif_speed(tmp)
            results['whatif'] = wi
            ok &= wi['x_real_time'] >= 100
            lines.append(
                f'| what-if, {wi["recorded_seconds"]:g} s at {wi["rate_hz"]:g} Hz grid run | '
                f'{wi["x_real_time"]:,.0f}x real time ({wi["us_per_state"]:.0f} us/state; '
                f'{wi["x_real_time_with_png"]:,.0f}x with the PNG) | >= 100x |')
    return RecorderBench(lines, results, ok)


def _confine_dds_if_unset() -> None:
    from selfstab_ros.ros.network import confine, pid_domain
    confine(os.environ.get('ROS_DOMAIN_ID') or pid_domain(os.getppid()))


if __name__ == '__main__':  # the publisher child of _spawn_publisher, not a command
    _confine_dds_if_unset()
    print(json.dumps(publish(**json.loads(sys.argv[1]))), flush=True)
