"""The recorder node: every configured topic, as raw CDR, into a rosbag2-compatible MCAP file.

``ros2 run selfstab_ros recorder --ros-args -p output:=run.mcap`` or, in-process (the demo)::

    recorder = RecorderNode(parameter_overrides=[Parameter('output', value='run.mcap')])
    executor.add_node(recorder)
    ...
    summary = recorder.close()   # finishes the file; summary.dropped == 0 when nothing was lost

Subscriptions are ``raw=True``: the bytes are written as they arrive (log time = receive time,
publish time = the publisher's source timestamp). Types come from the ``types`` parameter or
are discovered from the graph (polled every ``discovery_period`` s). The node itself only
converts; writing lives in ``selfstab_ros.recording.writer`` and counting in ``.counting``.
"""
from __future__ import annotations

import importlib
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.counting import SequenceCounter, sequence_number
from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos, profile_from_policies
from selfstab_ros.recording.schemas import message_schema, normalize_type_name
from selfstab_ros.recording.writer import McapWriter, WriterConfig

#: docs/interfaces.md: the topics recorded by default.
DEFAULT_TOPICS = ('state', 'nominal_cmd', 'cmd', '/diagnostics', 'supervisor_events',
                  'perturbations', 'episodes')
#: Topics whose type the contract fixes; the others are discovered from the graph.
DEFAULT_TYPES = ('/diagnostics=diagnostic_msgs/msg/DiagnosticArray',
                 'supervisor_events=std_msgs/msg/String', 'perturbations=std_msgs/msg/String',
                 'episodes=std_msgs/msg/String')
_JSON_TYPE = 'std_msgs/msg/String'
#: Deep reader queues: DDS keeps receiving in its own threads while Python is descheduled or
#: busy compressing a chunk; 10000 messages is half a second at 20k msg/s.
DEFAULT_QOS_DEPTH = 10000


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, gathered (see ``docs/recording.md``)."""

    output: str
    topics: tuple[str, ...]
    types: dict[str, str]
    writer: WriterConfig
    qos_depth: int = DEFAULT_QOS_DEPTH
    discovery_period: float = 0.5
    status_period: float = 5.0
    drain: int = 256
    diagnostics: bool = True


@dataclass(frozen=True)
class TopicStatus:
    """Per-topic accounting: received from DDS, sent by the publisher (from seq), written."""

    topic: str
    type: str
    received: int
    written: int
    sent: int | None
    missing: int
    before_first: int
    incompatible_qos: int = 0
    qos: str = ''
    resubscribed: int = 0


@dataclass(frozen=True)
class RecorderSummary:
    """What a recording holds and what, if anything, was lost."""

    files: tuple[str, ...]
    topics: tuple[TopicStatus, ...]
    received: int
    written: int
    missing: int
    unsubscribed: tuple[str, ...] = field(default_factory=tuple)

    @property
    def incompatible_qos(self) -> int:
        """Incompatible-QoS events over all topics (a publisher this recorder could not match)."""
        return sum(t.incompatible_qos for t in self.topics)

    @property
    def dropped(self) -> int:
        """Messages lost between publishers and file (seq gaps plus received-not-written)."""
        return self.missing + max(self.received - self.written, 0)

    def to_json(self) -> str:
        """Return the summary as one JSON line."""
        d = asdict(self)
        d['dropped'] = self.dropped
        d['incompatible_qos'] = self.incompatible_qos
        return json.dumps(d, sort_keys=True)


def get_message(type_name: str) -> Any:
    """Return the Python class of ``pkg/msg/Type`` (what rosidl_runtime_py would give)."""
    pkg, ns, typ = normalize_type_name(type_name).split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), typ)


def _qos_text(qos: QoSProfile) -> str:
    reliable = 'reliable' if qos.reliability == ReliabilityPolicy.RELIABLE else 'best_effort'
    durable = ('transient_local' if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else 'volatile')
    return f'{reliable}/{durable}'


def _parse_types(entries: Sequence[str]) -> dict[str, str]:
    types: dict[str, str] = {}
    for entry in entries:
        if not entry.strip():
            continue
        topic, sep, typ = entry.partition('=')
        if not sep or not topic.strip() or not typ.strip():
            raise ConfigError(f'types entry {entry!r} is not "topic=pkg/msg/Type"')
        types[topic.strip()] = normalize_type_name(typ.strip())
    return types


class RecorderNode(Node):
    """Record configured topics to MCAP; see the module docstring."""

    def __init__(self, node_name: str = 'recorder', **kwargs: Any) -> None:
        """Declare parameters, open the file and subscribe to every topic whose type is known.

        Keyword arguments go to ``rclpy.node.Node`` (``context``, ``namespace``,
        ``parameter_overrides``, ...).

        Raises:
            ConfigError: a parameter value is invalid.
            RecordingError: the output file cannot be created.

        """
        super().__init__(node_name, **kwargs)
        self.config = self._declare()
        self._writer = McapWriter(
            self.config.output, self.config.writer,
            description={'node': self.get_fully_qualified_name(),
                         'topics': ','.join(self.config.topics)})
        self._resolved: dict[str, str] = {}
        self._slots: dict[str, list[int]] = {}
        self._types: dict[str, str] = {}
        self._counters: dict[str, SequenceCounter] = {}
        self._subs: dict[str, Any] = {}
        self._sub_specs: dict[str, tuple[Any, Any, list[Any]]] = {}
        self._incompatible: dict[str, int] = {}
        self._resubscribed: dict[str, int] = {}
        self._adapt_timer: Any = None
        self._closed = False
        self._summary: RecorderSummary | None = None
        for topic in self.config.topics:
            self._resolved[topic] = self.resolve_topic_name(topic)
        self._discover()
        self._discovery_timer = self.create_timer(self.config.discovery_period, self._discover)
        flush = self.config.writer.flush_interval
        self._flush_timer = self.create_timer(flush, self._flush) if flush > 0 else None
        self._status_timer = (self.create_timer(self.config.status_period, self._log_status)
                              if self.config.status_period > 0 else None)
        self._diagnostics = (self.create_publisher(DiagnosticArray, '/diagnostics', 10)
                             if self.config.diagnostics else None)
        self.get_logger().info(
            f'recording {len(self.config.topics)} topics to {self.config.output} '
            f'({self.config.writer.compression}, chunk {self.config.writer.chunk_size} B)')

    # --- parameters --------------------------------------------------------------------------

    def _declare(self) -> RecorderConfig:
        stamp = time.strftime('%Y%m%d-%H%M%S')
        d = WriterConfig()
        spec: list[tuple[str, Any, str]] = [
            ('output', f'selfstab_{stamp}.mcap', 'MCAP file to write (split files get _1, _2)'),
            ('topics', list(DEFAULT_TOPICS), 'topics to record (relative names resolve)'),
            ('types', list(DEFAULT_TYPES),
             'topic=pkg/msg/Type entries; other topics take their type from the graph'),
            ('compression', d.compression, 'chunk compression: zstd, lz4 or none'),
            ('chunk_size', d.chunk_size, 'uncompressed bytes per chunk'),
            ('flush_interval', d.flush_interval,
             'seconds; an open chunk is written at least this often (bounds loss on SIGKILL)'),
            ('split_size', d.split_size, 'bytes per file before splitting; 0 never'),
            ('split_duration', d.split_duration, 'seconds per file before splitting; 0 never'),
            ('rosbag2_metadata', d.rosbag2_metadata, 'write the rosbag2 metadata record'),
            ('qos_depth', DEFAULT_QOS_DEPTH,
             'subscription history depth (keep_last); absorbs executor stalls'),
            ('discovery_period', 0.5, 'seconds between graph polls for topic types'),
            ('status_period', 5.0, 'seconds between status log lines; 0 off'),
            ('drain', 256, 'messages taken per callback beyond the first (0: one per callback)'),
            ('diagnostics', True,
             'publish the recorder status on /diagnostics (with each status line and on an '
             'incompatible-QoS event)'),
        ]
        for name, default, text in spec:
            self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=True))
        p = {name: self.get_parameter(name).value for name, _, _ in spec}
        try:
            writer = WriterConfig(
                compression=str(p['compression']), chunk_size=int(p['chunk_size']),
                flush_interval=float(p['flush_interval']), split_size=int(p['split_size']),
                split_duration=float(p['split_duration']),
                rosbag2_metadata=bool(p['rosbag2_metadata']))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f'recorder parameters: {exc}') from None
        topics = tuple(t for t in p['topics'] if t)
        if not topics:
            raise ConfigError('topics is empty: nothing to record')
        if int(p['qos_depth']) < 1:
            raise ConfigError(f'qos_depth must be >= 1, got {p["qos_depth"]}')
        if float(p['discovery_period']) <= 0:
            raise ConfigError(
                f'discovery_period must be > 0, got {p["discovery_period"]}')
        return RecorderConfig(str(p['output']), topics, _parse_types(p['types']), writer,
                              int(p['qos_depth']), float(p['discovery_period']),
                              float(p['status_period']), int(p['drain']),
                              bool(p['diagnostics']))

    # --- subscriptions -----------------------------------------------------------------------

    def _configured_type(self, topic: str) -> str | None:
        resolved = self._resolved[topic]
        return self.config.types.get(topic) or self.config.types.get(resolved)

    def _discover(self) -> None:
        if self._closed:
            self._discovery_timer_cancel()
            return
        self._adapt_qos()
        pending = [t for t in self.config.topics if t not in self._subs]
        if not pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in pending:
            typ = self._configured_type(topic)
            if typ is None:
                found = graph.get(self._resolved[topic], [])
                if not found:
                    continue
                if len(found) > 1:
                    self.get_logger().warning(
                        f'{self._resolved[topic]} has several types {found}; recording {found[0]}')
                typ = normalize_type_name(found[0])
            self._subscribe(topic, typ)

    def _discovery_timer_cancel(self) -> None:
        timer = getattr(self, '_discovery_timer', None)
        if timer is not None:
            timer.cancel()

    def _request_qos(self, name: str) -> QoSProfile:
        # Like rosbag2: reliable only if every publisher is, transient_local only if every
        # publisher is; with no publisher yet, reliable and volatile (adapted when one appears).
        qos = QoSProfile(depth=self.config.qos_depth)
        infos = self.get_publishers_info_by_topic(name)
        if infos and any(i.qos_profile.reliability != ReliabilityPolicy.RELIABLE
                         for i in infos):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                         for i in infos):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
        return qos

    def _adapt_qos(self) -> None:
        """Re-subscribe a topic whose subscription cannot match one of its publishers.

        A reliable subscription does not match a best-effort publisher, a transient-local one
        does not match a volatile publisher: when such a publisher appears (polled with the
        discovery period, and at once on an incompatible-QoS event) the subscription is made
        again with the QoS the publishers now call for, as ``ros2 bag record`` does.
        """
        if self._adapt_timer is not None:
            self.destroy_timer(self._adapt_timer)
            self._adapt_timer = None
        if self._closed:
            return
        for topic, sub in list(self._subs.items()):
            if sub is None:
                continue
            name = self._resolved[topic]
            want = self._request_qos(name)
            have = sub.qos_profile
            if (want.reliability, want.durability) == (have.reliability, have.durability):
                continue
            incompatible = (
                (have.reliability == ReliabilityPolicy.RELIABLE
                 and want.reliability != ReliabilityPolicy.RELIABLE)
                or (have.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    and want.durability != DurabilityPolicy.TRANSIENT_LOCAL))
            if not incompatible:
                continue  # rosbag2 does not upgrade a working subscription either
            msg_class, callback, take = self._sub_specs[name]
            self.destroy_subscription(sub)
            self._subs[topic] = self._create_subscription(name, msg_class, callback, take, want)
            self._resubscribed[name] = self._resubscribed.get(name, 0) + 1
            self.get_logger().info(
                f're-subscribed {name} {_qos_text(want)} to match its publishers')

    def _on_incompatible(self, name: str, event: Any) -> None:
        self._incompatible[name] = (self._incompatible.get(name, 0)
                                    + max(int(getattr(event, 'total_count_change', 1)), 1))
        if self._adapt_timer is None and not self._closed:
            # not from inside the subscription's own event callback: on the next spin
            self._adapt_timer = self.create_timer(0.0, self._adapt_qos)
        self._publish_diagnostics()

    def _create_subscription(self, name: str, msg_class: Any, callback: Any, take: list[Any],
                             qos: QoSProfile) -> Any:
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda event: self._on_incompatible(name, event))
        # rclpy passes MessageInfo to two-argument callbacks; its annotations omit that form
        sub = self.create_subscription(msg_class, name, callback,  # type: ignore[arg-type]
                                       qos, raw=True, event_callbacks=events)
        take[:] = [sub.handle.take_message]
        return sub

    def _subscribe(self, topic: str, typ: str) -> None:
        try:
            msg_class = get_message(typ)
            message_schema(typ)  # fail here, not in a callback, when the .msg is missing
        except (AttributeError, ModuleNotFoundError, ValueError, RecordingError) as exc:
            self.get_logger().error(f'cannot record {topic}: type {typ} not available ({exc})')
            self._subs[topic] = None
            return
        name = self._resolved[topic]
        self._types[name] = typ
        counter = SequenceCounter()
        self._counters[name] = counter
        json_topic = typ == _JSON_TYPE
        write = self._writer.write
        slot = [0]  # the writer's topic id, set at the first message
        self._slots[name] = slot
        take: list[Any] = []  # the subscription's take_message, set below
        drain = self.config.drain

        # One closure per topic keeps the per-message path short: count, write. After the
        # message the executor handed over, it takes what else is already queued on this
        # subscription (up to ``drain``): the executor's per-callback overhead, not the
        # writing, limits ingest, so a burst costs one executor round instead of one each.
        # No lock: close() must run on the spinning thread or after spinning stopped.
        if json_topic:
            def callback(data: bytes, info: dict[str, Any]) -> None:
                if self._closed:
                    return
                tid = slot[0] or self._add_channel(name)
                left = drain
                while True:
                    counter.add(sequence_number(data))
                    write(tid, data, info['received_timestamp'], info['source_timestamp'])
                    if not left:
                        return
                    left -= 1
                    got = take[0](msg_class, True)
                    if got is None:
                        return
                    data, info = got
        else:
            def callback(data: bytes, info: dict[str, Any]) -> None:
                if self._closed:
                    return
                tid = slot[0] or self._add_channel(name)
                left = drain
                while True:
                    counter.received += 1
                    write(tid, data, info['received_timestamp'], info['source_timestamp'])
                    if not left:
                        return
                    left -= 1
                    got = take[0](msg_class, True)
                    if got is None:
                        return
                    data, info = got

        qos = self._request_qos(name)
        self._sub_specs[name] = (msg_class, callback, take)
        self._subs[topic] = self._create_subscription(name, msg_class, callback, take, qos)
        self.get_logger().info(f'recording {name} [{typ}] {_qos_text(qos)}')

    def _add_channel(self, name: str) -> int:
        # At the first message the publishers are known: record their offered QoS and type
        # hash in the channel, as rosbag2 does.
        infos = self.get_publishers_info_by_topic(name)
        profiles: list[QosProfile] = []
        type_hash = ''
        for info in infos:
            q = info.qos_profile
            profiles.append(profile_from_policies(
                q.history, q.depth, q.reliability, q.durability, q.deadline.nanoseconds,
                q.lifespan.nanoseconds, q.liveliness, q.liveliness_lease_duration.nanoseconds,
                q.avoid_ros_namespace_conventions))
            type_hash = type_hash or str(getattr(info, 'topic_type_hash', '') or '')
        if not type_hash.startswith('RIHS01_'):
            type_hash = ''
        tid = self._writer.add_topic(name, self._types[name],
                                     offered_qos_profiles=dump_offered_qos(profiles),
                                     type_hash=type_hash)
        self._slots[name][0] = tid
        return tid

    # --- status ------------------------------------------------------------------------------

    def _flush(self) -> None:
        if not self._closed:
            self._writer.maybe_flush(time.time_ns())

    def status(self) -> RecorderSummary:
        """Return the accounting so far (or the final one after ``close``)."""
        if self._summary is not None:
            return self._summary
        written = self._writer.counts()
        topics = []
        qos_of = {self._resolved[t]: _qos_text(sub.qos_profile)
                  for t, sub in self._subs.items() if sub is not None}
        for name, typ in self._types.items():
            c = self._counters[name]
            topics.append(TopicStatus(name, typ, c.received, written.get(name, 0), c.sent,
                                      c.missing, c.before_first,
                                      self._incompatible.get(name, 0), qos_of.get(name, ''),
                                      self._resubscribed.get(name, 0)))
        unsubscribed = tuple(self._resolved[t] for t in self.config.topics
                             if self._subs.get(t) is None)
        return RecorderSummary(
            tuple(str(p) for p in self._written_paths()), tuple(topics),
            sum(t.received for t in topics), sum(t.written for t in topics),
            sum(t.missing for t in topics), unsubscribed)

    def _written_paths(self) -> tuple[Path, ...]:
        return self._writer.paths

    def _log_status(self) -> None:
        s = self.status()
        self.get_logger().info(
            f'received {s.received}, written {s.written}, missing (seq gaps) {s.missing}'
            + (f', incompatible QoS events {s.incompatible_qos}' if s.incompatible_qos else '')
            + (f', not yet subscribed: {", ".join(s.unsubscribed)}' if s.unsubscribed else ''))
        self._publish_diagnostics(s)

    def _publish_diagnostics(self, s: RecorderSummary | None = None) -> None:
        """Publish the accounting on /diagnostics: WARN on drops or incompatible QoS."""
        if self._diagnostics is None or self._closed or not self.context.ok():
            return
        s = s or self.status()
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: recorder',
                                  hardware_id=self.get_fully_qualified_name())
        problems = s.dropped or s.incompatible_qos
        status.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        status.message = (f'dropped {s.dropped}, incompatible QoS events {s.incompatible_qos}'
                          if problems else 'recording')
        values = [('received', s.received), ('written', s.written), ('dropped', s.dropped),
                  ('incompatible_qos', s.incompatible_qos)]
        for t in s.topics:
            values += [(f'{t.topic} received', t.received), (f'{t.topic} qos', t.qos)]
            if t.incompatible_qos:
                values.append((f'{t.topic} incompatible_qos', t.incompatible_qos))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(msg)

    def close(self) -> RecorderSummary:
        """Stop recording and finish the file (summary, footer); idempotent.

        Call it from the thread that spins this node's executor, or after spinning stopped
        (callbacks and close are not locked against each other, to keep ingest fast).

        The final accounting is also stored in the file as a ``selfstab_recorder_status``
        metadata record and logged.
        """
        if self._summary is not None:
            return self._summary
        self._closed = True
        before = self.status()
        for timer in (self._discovery_timer, self._flush_timer, self._status_timer,
                      self._adapt_timer):
            if timer is not None:
                timer.cancel()
        for sub in self._subs.values():
            if sub is not None:
                try:
                    self.destroy_subscription(sub)
                except Exception:  # noqa: BLE001, S110 - context already shut down: nothing to do
                    pass
        self._subs = {t: None for t in self._subs}
        try:
            self._writer.add_metadata('selfstab_recorder_status', {'summary': before.to_json()})
        except Exception as exc:  # noqa: BLE001 - never lose the file over the status record
            self.get_logger().warning(f'could not store the status record: {exc}')
        result = self._writer.close()
        final = RecorderSummary(tuple(str(p) for p in result.paths), before.topics,
                                before.received, result.messages, before.missing,
                                before.unsubscribed)
        self._summary = final
        text = (f'closed {", ".join(final.files)}: received {final.received}, written '
                f'{final.written}, dropped {final.dropped} (seq gaps {final.missing})'
                + (f', incompatible QoS events {final.incompatible_qos}'
                   if final.incompatible_qos else ''))
        if self.context.ok():
            logger = self.get_logger()
            (logger.info if final.dropped == 0 else logger.warning)(text)
        else:  # after SIGINT/SIGTERM rclpy logging can no longer reach /rosout
            print(f'[recorder] {text}', file=sys.stderr, flush=True)
        return final

    def destroy_node(self) -> None:
        """Finish the file, then destroy the node."""
        try:
            self.close()
        except RecordingError as exc:
            self.get_logger().error(f'closing the recording failed: {exc}')
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the recorder until SIGINT/SIGTERM, then finish the file and print the summary.

    Spun by a SingleThreadedExecutor: the callbacks need MessageInfo (the publisher's source
    timestamp is the publish time), which this rclpy's EventsExecutor cannot deliver (it
    raises SystemError), and draining each subscription per callback makes the plain executor
    as fast as a bare EventsExecutor subscriber here (docs/recording.md has the numbers).
    """
    rclpy.init(args=args)
    node: RecorderNode | None = None
    try:
        node = RecorderNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RecordingError, ConfigError) as exc:
        print(f'recorder: {exc}', file=sys.stderr)
    finally:
        if node is not None:
            summary = node.close()
            print(summary.to_json(), flush=True)
            node.destroy_node()
        rclpy.try_shutdown()


__all__ = ['DEFAULT_TOPICS', 'DEFAULT_TYPES', 'Parameter', 'RecorderConfig', 'RecorderNode',
           'RecorderSummary', 'TopicStatus', 'main']


if __name__ == '__main__':
    main()
