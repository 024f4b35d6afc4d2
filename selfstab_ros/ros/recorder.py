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
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.paramspec import ParamSpec, QosDefault, qos_specs, read_qos
from selfstab_ros.recording.adaptive_qos import AdaptiveQos, Policies, requested
from selfstab_ros.recording.counting import SequenceCounter, sequence_number
from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos, profile_from_policies
from selfstab_ros.recording.schemas import message_schema, normalize_type_name
from selfstab_ros.recording.writer import McapWriter, WriterConfig
from selfstab_ros.ros.executors import Executable, run_node
from selfstab_ros.ros.params import declare_all, qos_profile

#: docs/interfaces.md: the topics recorded by default.
DEFAULT_TOPICS = ('state', 'nominal_cmd', 'cmd', '/diagnostics', 'supervisor_events',
                  'perturbations', 'episodes', 'supervisor/config')
#: Topics whose type the contract fixes; the others are discovered from the graph.
DEFAULT_TYPES = ('/diagnostics=diagnostic_msgs/msg/DiagnosticArray',
                 'supervisor_events=std_msgs/msg/String', 'perturbations=std_msgs/msg/String',
                 'episodes=std_msgs/msg/String', 'supervisor/config=std_msgs/msg/String')
#: Latched topics (a transient-local publisher's last message): subscribed transient local
#: before their publisher is seen, so a recorder that starts late still gets it.
DEFAULT_LATCHED = ('supervisor/config',)
_JSON_TYPE = 'std_msgs/msg/String'
#: Deep reader queues: DDS keeps receiving in its own threads while Python is descheduled or
#: busy compressing a chunk; 10000 messages is half a second at 20k msg/s.
DEFAULT_QOS_DEPTH = 10000
_WRITER = WriterConfig()
_BIG = 2**62
#: The recorder's own publisher with configurable QoS (``qos.diagnostics.*``). Recorded topics
#: take their reliability and durability from their publishers (``ros2 bag record`` does the
#: same), and their depth from ``qos_depth``.
QOS_TOPICS = {'diagnostics': QosDefault(10)}
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('output', '', 'MCAP file to write (split files get _1, _2); empty: '
              'selfstab_<date>-<time>.mcap in the working directory', True),
    ParamSpec('topics', list(DEFAULT_TOPICS), 'topics to record (relative names resolve)',
              True, array_type='string'),
    ParamSpec('types', list(DEFAULT_TYPES), 'topic=pkg/msg/Type entries; other topics take '
              'their type from the graph', True, array_type='string'),
    ParamSpec('latched', list(DEFAULT_LATCHED), 'topics subscribed transient local before '
              'their publisher is seen (a latched publisher sent its last message before the '
              "recorder started); the supervisor's ~/config", True, array_type='string'),
    ParamSpec('compression', _WRITER.compression, 'chunk compression', True,
              choices=('zstd', 'lz4', 'none')),
    ParamSpec('chunk_size', _WRITER.chunk_size, 'uncompressed bytes per chunk', True, 1024,
              _BIG),
    ParamSpec('flush_interval', _WRITER.flush_interval, 'seconds; an open chunk is written at '
              'least this often (bounds loss on SIGKILL); 0: never', True, 0.0, 1e9),
    ParamSpec('split_size', _WRITER.split_size, 'bytes per file before splitting (0 or >= '
              '16384); 0: never', True, 0, _BIG),
    ParamSpec('split_duration', _WRITER.split_duration, 'seconds per file before splitting; '
              '0: never', True, 0.0, 1e9),
    ParamSpec('rosbag2_metadata', _WRITER.rosbag2_metadata, 'write the rosbag2 metadata '
              'record', True),
    ParamSpec('qos_depth', DEFAULT_QOS_DEPTH, 'history depth (keep last) of every recording '
              'subscription; absorbs executor stalls', True, 1, 10**7),
    ParamSpec('discovery_period', 0.5, 'seconds between graph polls for topic types', True,
              0.001, 3600.0),
    ParamSpec('status_period', 5.0, 'seconds between status log lines; 0: off', True, 0.0,
              1e6),
    ParamSpec('drain', 256, 'messages taken per callback beyond the first (0: one per '
              'callback)', True, 0, 10**6),
    ParamSpec('diagnostics', True, 'publish the recorder status on /diagnostics (with each '
              'status line and on an incompatible-QoS event)', True),
    *qos_specs(QOS_TOPICS),
)


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, gathered (see ``PARAMETERS`` and ``docs/recording.md``)."""

    output: str
    topics: tuple[str, ...]
    types: dict[str, str]
    writer: WriterConfig
    qos_depth: int = DEFAULT_QOS_DEPTH
    discovery_period: float = 0.5
    status_period: float = 5.0
    drain: int = 256
    diagnostics: bool = True
    diagnostics_qos: QoSProfile | None = None
    latched: tuple[str, ...] = DEFAULT_LATCHED

    @classmethod
    def from_values(cls, p: dict[str, Any]) -> RecorderConfig:
        """Build from the declared ``{name: value}``.

        Raises:
            ConfigError: an invalid value (named), e.g. an empty topic list.

        """
        writer = WriterConfig(
            compression=str(p['compression']), chunk_size=int(p['chunk_size']),
            flush_interval=float(p['flush_interval']), split_size=int(p['split_size']),
            split_duration=float(p['split_duration']),
            rosbag2_metadata=bool(p['rosbag2_metadata']))
        topics = tuple(t for t in p['topics'] if t)
        if not topics:
            raise ConfigError('topics is empty: nothing to record')
        output = str(p['output']) or f'selfstab_{time.strftime("%Y%m%d-%H%M%S")}.mcap'
        qos = qos_profile(read_qos(p, QOS_TOPICS)['diagnostics'])
        return cls(output, topics, _parse_types(p['types']), writer, int(p['qos_depth']),
                   float(p['discovery_period']), float(p['status_period']), int(p['drain']),
                   bool(p['diagnostics']), qos, tuple(t for t in p['latched'] if t))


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


def policies(qos: Any) -> Policies:
    """Return the reliability and durability of an rclpy profile in rosbag2's names."""
    reliable = 'reliable' if qos.reliability == ReliabilityPolicy.RELIABLE else 'best_effort'
    durable = ('transient_local' if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else 'volatile')
    return Policies(reliable, durable)


def _profile(depth: int, want: Policies) -> QoSProfile:
    qos = QoSProfile(depth=depth)
    if want.reliability != 'reliable':
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    if want.durability == 'transient_local':
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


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


def _recording_callback(name: str, json_topic: bool, write: Any, counter: SequenceCounter,
                        slot: list[int], take: list[Any], msg_class: Any, drain: int,
                        node: RecorderNode) -> Any:
    """Return the subscription callback of one topic: count, write, drain what is queued.

    One closure per topic keeps the per-message path short. After the message the executor
    handed over, it takes what else is already queued on this subscription (up to ``drain``):
    the executor's per-callback overhead, not the writing, limits ingest, so a burst costs one
    executor round instead of one each. No lock: close() must run on the spinning thread or
    after spinning stopped.
    """
    def callback(data: bytes, info: dict[str, Any]) -> None:
        if node.closed:
            return
        tid = slot[0] or node.add_channel(name)
        left = drain
        while True:
            if json_topic:
                counter.add(sequence_number(data))
            else:
                counter.received += 1
            write(tid, data, info['received_timestamp'], info['source_timestamp'])
            if not left:
                return
            left -= 1
            got = take[0](msg_class, True)
            if got is None:
                return
            data, info = got
    return callback


def diagnostics_status(s: RecorderSummary, name: str) -> DiagnosticStatus:
    """Return the recorder's DiagnosticStatus: WARN on drops or incompatible QoS."""
    status = DiagnosticStatus(name=f'{name}: recorder', hardware_id=name)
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
    return status


class RecorderNode(Node):
    """Record configured topics to MCAP; see the module docstring."""

    def __init__(self, node_name: str = 'recorder', *,
                 on_open: Callable[[RecorderNode], None] | None = None, **kwargs: Any) -> None:
        """Declare parameters, open the file and subscribe to every topic whose type is known.

        ``on_open`` is called with the node as soon as its file is open: a start-up that
        ends early (Ctrl-C, an error) still finishes the file, and the caller then holds the
        node to report it (``main`` prints the summary). Other keyword arguments go to
        ``rclpy.node.Node`` (``context``, ``namespace``, ``parameter_overrides``, ...).

        Raises:
            ConfigError: a parameter value is invalid (one line naming it).
            RecordingError: the output file cannot be created.

        """
        super().__init__(node_name, **kwargs)
        self.config = RecorderConfig.from_values(declare_all(self, PARAMETERS))
        self._resolved = {t: self.resolve_topic_name(t) for t in self.config.topics}
        self._latched = {self.resolve_topic_name(t) for t in self.config.latched}
        self._slots: dict[str, list[int]] = {}
        self._types: dict[str, str] = {}
        self._counters: dict[str, SequenceCounter] = {}
        self._subs: dict[str, Any] = {}
        self._sub_specs: dict[str, tuple[Any, Any, list[Any]]] = {}
        self.adaptive = AdaptiveQos()
        self._adapt_timer: Any = None
        self._discovery_timer: Any = None
        self._flush_timer: Any = None
        self._status_timer: Any = None
        self._diagnostics: Any = None
        self.closed = False
        self._summary: RecorderSummary | None = None
        self._writer = McapWriter(
            self.config.output, self.config.writer,
            description={'node': self.get_fully_qualified_name(),
                         'topics': ','.join(self.config.topics)})
        try:
            if on_open is not None:
                on_open(self)
            self._start()
        except BaseException:
            self.close()  # never leave the file without its summary and footer
            raise

    def _start(self) -> None:
        """Subscribe to what is known now; start the timers and the diagnostics."""
        self._discover()
        self._discovery_timer = self.create_timer(self.config.discovery_period, self._discover)
        flush = self.config.writer.flush_interval
        self._flush_timer = self.create_timer(flush, self._flush) if flush > 0 else None
        self._status_timer = (self.create_timer(self.config.status_period, self._log_status)
                              if self.config.status_period > 0 else None)
        self._diagnostics = (self.create_publisher(DiagnosticArray, '/diagnostics',
                                                   self.config.diagnostics_qos or 10)
                             if self.config.diagnostics else None)
        self.get_logger().info(
            f'recording {len(self.config.topics)} topics to {self.config.output} '
            f'({self.config.writer.compression}, chunk {self.config.writer.chunk_size} B)')

    # --- subscriptions -----------------------------------------------------------------------

    def _configured_type(self, topic: str) -> str | None:
        resolved = self._resolved[topic]
        return self.config.types.get(topic) or self.config.types.get(resolved)

    def _discover(self) -> None:
        if self.closed:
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

    def _offered(self, name: str) -> list[Policies]:
        return [policies(i.qos_profile) for i in self.get_publishers_info_by_topic(name)]

    def _adapt_qos(self) -> None:
        """Re-subscribe a topic whose subscription cannot match one of its publishers.

        Polled with the discovery period, and at once on an incompatible-QoS event; the rule
        is :class:`selfstab_ros.recording.adaptive_qos.AdaptiveQos`'s.
        """
        if self._adapt_timer is not None:
            self.destroy_timer(self._adapt_timer)
            self._adapt_timer = None
        if self.closed:
            return
        for topic, sub in list(self._subs.items()):
            if sub is None:
                continue
            name = self._resolved[topic]
            offered = self._offered(name)
            if not offered:  # no publisher to match (a latched topic waits transient local)
                continue
            want = self.adaptive.adapt(name, policies(sub.qos_profile), offered)
            if want is None:
                continue
            msg_class, callback, take = self._sub_specs[name]
            self.destroy_subscription(sub)
            self._subs[topic] = self._create_subscription(
                name, msg_class, callback, take, _profile(self.config.qos_depth, want))
            self.get_logger().info(f're-subscribed {name} {want.text} to match its publishers')

    def _on_incompatible(self, name: str, event: Any) -> None:
        self.adaptive.on_incompatible(name, int(getattr(event, 'total_count_change', 1)))
        if self._adapt_timer is None and not self.closed:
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
        counter = self._counters[name] = SequenceCounter()
        slot = self._slots[name] = [0]  # the writer's topic id, set at the first message
        take: list[Any] = []  # the subscription's take_message, set below
        callback = _recording_callback(name, typ == _JSON_TYPE, self._writer.write, counter,
                                       slot, take, msg_class, self.config.drain, self)
        offered = self._offered(name)
        want = requested(offered)
        if not offered and name in self._latched:
            want = Policies(want.reliability, 'transient_local')
        self._sub_specs[name] = (msg_class, callback, take)
        self._subs[topic] = self._create_subscription(
            name, msg_class, callback, take, _profile(self.config.qos_depth, want))
        self.get_logger().info(f'recording {name} [{typ}] {want.text}')

    def add_channel(self, name: str) -> int:
        """Register ``name`` with the writer at its first message; return the topic id.

        The publishers are known then: their offered QoS and type hash go into the channel, as
        rosbag2 does.
        """
        profiles: list[QosProfile] = []
        type_hash = ''
        for info in self.get_publishers_info_by_topic(name):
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
        if not self.closed:
            self._writer.maybe_flush(time.time_ns())

    def status(self) -> RecorderSummary:
        """Return the accounting so far (or the final one after ``close``)."""
        if self._summary is not None:
            return self._summary
        written = self._writer.counts()
        topics = []
        qos_of = {self._resolved[t]: policies(sub.qos_profile).text
                  for t, sub in self._subs.items() if sub is not None}
        a = self.adaptive
        for name, typ in self._types.items():
            c = self._counters[name]
            topics.append(TopicStatus(name, typ, c.received, written.get(name, 0), c.sent,
                                      c.missing, c.before_first, a.incompatible.get(name, 0),
                                      qos_of.get(name, ''), a.resubscribed.get(name, 0)))
        unsubscribed = tuple(self._resolved[t] for t in self.config.topics
                             if self._subs.get(t) is None)
        return RecorderSummary(
            tuple(str(p) for p in self._writer.paths), tuple(topics),
            sum(t.received for t in topics), sum(t.written for t in topics),
            sum(t.missing for t in topics), unsubscribed)

    def _log_status(self) -> None:
        s = self.status()
        self.get_logger().info(
            f'received {s.received}, written {s.written}, missing (seq gaps) {s.missing}'
            + (f', incompatible QoS events {s.incompatible_qos}' if s.incompatible_qos else '')
            + (f', not yet subscribed: {", ".join(s.unsubscribed)}' if s.unsubscribed else ''))
        self._publish_diagnostics(s)

    def _publish_diagnostics(self, s: RecorderSummary | None = None) -> None:
        """Publish the accounting on /diagnostics (:func:`diagnostics_status`)."""
        if self._diagnostics is None or self.closed or not self.context.ok():
            return
        msg = DiagnosticArray(status=[diagnostics_status(s or self.status(),
                                                         self.get_fully_qualified_name())])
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
        self.closed = True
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


class _Report:
    """``main``'s summary: printed once, as soon as the recording ends, whichever way it ends."""

    def __init__(self) -> None:
        self.opened: list[RecorderNode] = []  # the node, once its file is open
        self.printed = False

    def spin(self, node: RecorderNode) -> None:
        try:
            executor = SingleThreadedExecutor(context=node.context)
            executor.add_node(node)
            executor.spin()
        finally:
            self.print()  # before the node and the context are destroyed

    def print(self) -> None:
        if self.opened and not self.printed:
            self.printed = True
            print(self.opened[0].close().to_json(), flush=True)


def main(args: list[str] | None = None) -> None:
    """Run the recorder until SIGINT/SIGTERM, then finish the file and print the summary.

    ``--help`` prints the parameters and exits 0 before rclpy starts; exits 0 on Ctrl-C or an
    external shutdown, 2 with one line on stderr on a bad ``-p`` rule, params file,
    configuration or recording error (as every node's main,
    :func:`selfstab_ros.ros.executors.run_node`).
    Spun by a SingleThreadedExecutor: the callbacks need MessageInfo (the publisher's source
    timestamp is the publish time), which this rclpy's EventsExecutor cannot deliver (it
    raises SystemError), and draining each subscription per callback makes the plain executor
    as fast as a bare EventsExecutor subscriber here (docs/recording.md has the numbers).
    """
    executable = Executable(
        'recorder',
        'Records the configured topics, as raw CDR, into a rosbag2-compatible MCAP file '
        '(output), and prints what it received, wrote and dropped when it stops (Ctrl-C). '
        'See docs/recording.md.', PARAMETERS)
    report = _Report()
    try:
        run_node('recorder', lambda: RecorderNode(on_open=report.opened.append), args,
                 report.spin, executable)
    finally:
        report.print()  # a start-up that ended (a Ctrl-C) after the file was opened


__all__ = ['DEFAULT_TOPICS', 'DEFAULT_TYPES', 'PARAMETERS', 'Parameter', 'RecorderConfig',
           'RecorderNode', 'RecorderSummary', 'TopicStatus', 'diagnostics_status', 'main',
           'policies']


if __name__ == '__main__':
    main()
