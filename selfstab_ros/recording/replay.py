"""``selfstab replay``: republish an MCAP log like ``ros2 bag play``, or run a what-if offline.

``selfstab replay run.mcap [--rate 2] [--loop] [--topics /state /cmd] [--clock 100]``
publishes each recorded message (raw CDR, no re-serialization) at its recorded log time scaled
by the rate, with the recorded QoS where it is known, and optionally ``/clock``.

``selfstab replay run.mcap --what-if model.npz [--png timeline.png] [--json]`` runs the model's
Stabilizer over the recorded states without ROS (``whatif.py``) and prints the report.

``selfstab replay run.mcap --info`` prints what the file holds and what was lost if damaged.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfstab_ros.core import SelfStabError, StabilizerConfig
from selfstab_ros.recording.errors import ConfigurationError, RecordingError
from selfstab_ros.recording.qos import parse_offered_qos
from selfstab_ros.recording.reader import ChannelInfo, Recording
from selfstab_ros.recording.schemas import normalize_type_name


@dataclass(frozen=True)
class ReplayStats:
    """What a replay published and how punctual it was."""

    published: int
    per_topic: dict[str, int]
    loops: int
    max_lateness: float
    mean_lateness: float
    skipped_topics: tuple[str, ...]


def _message_class(type_name: str) -> Any:
    pkg, ns, typ = normalize_type_name(type_name).split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), typ)


def _qos_for(channel: ChannelInfo, depth: int = 1000) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    qos = QoSProfile(depth=depth)
    try:
        offered = parse_offered_qos(channel.metadata.get('offered_qos_profiles', ''))
    except ConfigurationError:
        offered = []
    if offered:
        if all(p.reliability == 'best_effort' for p in offered):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == 'transient_local' for p in offered):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


def replay(recording: Recording, node: Any, *, rate: float = 1.0, loops: int = 1,
           topics: Iterable[str] | None = None, clock_hz: float = 0.0,
           wait_for_subscribers: float = 0.0, log: Any = print) -> ReplayStats:
    """Republish ``recording`` through ``node``'s publishers with the recorded timing.

    ``loops`` <= 0 repeats until interrupted. The caller owns ``node`` and rclpy's lifetime.

    Raises:
        ConfigurationError: rate not positive, or nothing to publish.

    """
    if not rate > 0:
        raise ConfigurationError(f'rate must be > 0, got {rate}')
    ids = recording.select(list(topics) if topics is not None else None)
    pubs: dict[int, Any] = {}
    skipped = []
    for cid, ch in recording.channels.items():
        if ids is not None and cid not in ids:
            continue
        if ch.message_encoding != 'cdr' or not ch.type:
            skipped.append(ch.topic)
            continue
        try:
            cls = _message_class(ch.type)
        except (ImportError, AttributeError, SelfStabError) as exc:
            recording.report.warn(f'{ch.topic}: type {ch.type!r} not installed, skipped ({exc})')
            skipped.append(ch.topic)
            continue
        pubs[cid] = node.create_publisher(cls, ch.topic, _qos_for(ch))
    if not pubs:
        raise ConfigurationError(f'nothing to replay from {recording.path}')
    clock_pub = None
    if clock_hz > 0:
        from rosgraph_msgs.msg import Clock
        clock_pub = node.create_publisher(Clock, '/clock', 10)
    if wait_for_subscribers > 0:
        end = time.monotonic() + wait_for_subscribers
        while (any(p.get_subscription_count() == 0 for p in pubs.values())
               and time.monotonic() < end):
            time.sleep(0.02)
    counts = {recording.channels[c].topic: 0 for c in pubs}
    late_max, late_sum, n, loop = 0.0, 0.0, 0, 0
    first = recording.report.first_log_time or 0
    last = recording.report.last_log_time or first
    clock_period = 1.0 / clock_hz if clock_hz > 0 else 0.0
    while loops <= 0 or loop < loops:
        start = time.perf_counter()
        next_clock = start
        for m in recording.messages(None if ids is None else
                                    [recording.channels[c].topic for c in pubs]):
            pub = pubs.get(m.channel_id)
            if pub is None:
                continue
            due = start + (m.log_time - first) / 1e9 / rate
            while True:
                now = time.perf_counter()
                if clock_pub is not None and now >= next_clock:
                    _publish_clock(clock_pub, first + int((now - start) * rate * 1e9))
                    next_clock += clock_period
                    continue
                if now >= due:
                    break
                wake = min(due, next_clock) if clock_pub is not None else due
                time.sleep(max(0.0, min(wake - now, 0.05)))
            pub.publish(m.data)
            late = time.perf_counter() - due
            late_max = max(late_max, late)
            late_sum += late
            n += 1
            counts[recording.channels[m.channel_id].topic] += 1
        loop += 1
        # keep the recorded gap structure across loops: wait out the last message's slot
        gap_end = start + (last - first) / 1e9 / rate
        while time.perf_counter() < gap_end:
            time.sleep(0.001)
    _wait_for_acks(pubs.values())
    return ReplayStats(n, counts, loop, late_max, late_sum / n if n else 0.0, tuple(skipped))


def _wait_for_acks(pubs: Iterable[Any], timeout_s: float = 2.0) -> None:
    """Let reliable subscribers acknowledge the last messages before the caller exits.

    A process that destroys its publishers right after the last publish can lose messages
    still in flight, even on a reliable topic.
    """
    from rclpy.duration import Duration
    from rclpy.qos import ReliabilityPolicy
    for pub in pubs:
        if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
            pub.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9)))


def _publish_clock(pub: Any, t_ns: int) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='selfstab replay', description=__doc__.split('\n')[0])
    p.add_argument('file', help='MCAP file (ours, rosbag2 or any ros2-profile MCAP)')
    p.add_argument('--info', action='store_true', help='print what the file holds and exit')
    g = p.add_argument_group('republishing')
    g.add_argument('--rate', type=float, default=1.0, help='playback rate factor (default 1)')
    g.add_argument('--loop', action='store_true', help='repeat until interrupted')
    g.add_argument('--loops', type=int, default=1, help='repeat this many times (default 1)')
    g.add_argument('--topics', nargs='+', help='only these recorded topics')
    g.add_argument('--clock', type=float, nargs='?', const=100.0, default=0.0, metavar='HZ',
                   help='publish /clock from the recorded time at HZ (default 100 if given)')
    g.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait up to S seconds until every topic has a subscriber')
    g.add_argument('--delay', type=float, default=0.0, metavar='S',
                   help='sleep S seconds after creating publishers')
    w = p.add_argument_group('what-if (offline, no ROS)')
    w.add_argument('--what-if', metavar='MODEL', nargs='?', const='',
                   help='SafetyModel .npz to run over the states (none: --params-file model_path)')
    w.add_argument('--params-file', help="the supervisor node's --params-file: decide as it did")
    w.add_argument('--node-name', default='supervisor', help='node name in the parameter file')
    w.add_argument('--state-topic', default='state')
    w.add_argument('--nominal-topic', default='nominal_cmd')
    w.add_argument('--cmd-topic', default='cmd')
    w.add_argument('--events-topic', default='supervisor_events')
    w.add_argument('--episodes-topic', default='episodes')
    w.add_argument('--state-fields', default='',
                   help='comma-separated dotted fields making the state (default by type)')
    w.add_argument('--strategy', default='greedy', help='greedy, field or lookahead')
    w.add_argument('--nudge-period', type=int, default=1)
    w.add_argument('--exit-hysteresis', type=int, default=1)
    w.add_argument('--max-nudges', type=int, default=0)
    w.add_argument('--stop-command', type=float, default=-1.0,
                   help="the supervisor's stop command value (grid -1, lander 0)")
    w.add_argument('--png', help='write the timeline PNG here (default FILE.whatif.png)')
    w.add_argument('--no-png', action='store_true', help='do not write the PNG')
    w.add_argument('--json', action='store_true', help='print the report as JSON')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``selfstab replay``; return the exit code (0 ok, 1 error, 2 usage)."""
    a = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if a.what_if is not None:
            return _what_if(a)
        rec = Recording(a.file)
        if a.info:
            print(rec.report.describe())
            for ch in sorted(rec.channels.values(), key=lambda c: c.topic):
                print(f'  topic {ch.topic} [{ch.type or "?"}] {ch.message_encoding} '
                      f'hash={ch.metadata.get("topic_type_hash", "") or "-"}')
            for topic, (first, last, n) in sorted(rec.sequence_summary().items()):
                inside = last - first + 1 - n
                print(f'  seq on {topic}: {first}..{last}, {n} messages, {inside} missing '
                      'inside that range')
            return 0
        return _republish(a, rec)
    except (RecordingError, SelfStabError) as exc:
        print(f'selfstab replay: {exc}', file=sys.stderr)
        return 1


def _what_if(a: argparse.Namespace) -> int:
    from selfstab_ros.recording.whatif import WhatIfConfig, run_what_if
    cfg = WhatIfConfig(
        state_topic=a.state_topic, nominal_topic=a.nominal_topic, cmd_topic=a.cmd_topic,
        events_topic=a.events_topic, episodes_topic=a.episodes_topic,
        state_fields=tuple(f.strip() for f in a.state_fields.split(',') if f.strip()),
        stabilizer=StabilizerConfig(strategy=a.strategy, nudge_period=a.nudge_period,
                                    exit_hysteresis=a.exit_hysteresis,
                                    max_nudges=a.max_nudges),
        stop_command=a.stop_command, params_file=a.params_file, node_name=a.node_name,
        allow_damaged=getattr(a, 'allow_damaged', False))
    png = None if a.no_png else (a.png or str(Path(a.file).with_suffix('.whatif.png')))
    result = run_what_if(a.file, a.what_if or None, cfg, png=png)
    if a.json:
        print(json.dumps(result.to_dict(), indent=1, sort_keys=True))
    else:
        print(result.to_text())
        if png:
            print(f'timeline: {png}')
    return 0


def _republish(a: argparse.Namespace, rec: Recording) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node

    for w in rec.report.warnings:
        print(f'selfstab replay: warning: {w}', file=sys.stderr)
    rclpy.init()
    node = Node('selfstab_replay')
    try:
        if a.delay > 0:
            time.sleep(a.delay)
        stats = replay(rec, node, rate=a.rate, loops=0 if a.loop else a.loops, topics=a.topics,
                       clock_hz=a.clock, wait_for_subscribers=a.wait_for_subscribers)
        print(f'published {stats.published} messages in {stats.loops} loop(s); lateness mean '
              f'{stats.mean_lateness * 1e3:.2f} ms, max {stats.max_lateness * 1e3:.2f} ms'
              + (f'; skipped {", ".join(stats.skipped_topics)}' if stats.skipped_topics else ''),
              flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
