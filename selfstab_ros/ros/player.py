"""The replay player: republish a log through an rclpy node, like ``ros2 bag play``.

Messages come in log-time order across all channels and files (``bag.open_log``); each is
published as its recorded CDR bytes when the ``PlaybackClock`` says it is due. Flow control:
a reliable topic's publisher keeps every message until each subscriber acknowledged it
(``KEEP_ALL``, the DDS reliability protocol's own flow control), so a burst never overruns the
publisher's queue (the depth-1000 ``keep_last`` queue that lost messages before); before exit
the player waits for the last acknowledgements. ``ack_every`` N > 0 also waits for them every
N messages, which bounds the memory held for a stalled subscriber but costs up to a DDS
heartbeat period (about 3 s with Fast DDS here) per wait. A subscriber's own ``keep_last``
queue must hold what it cannot process during a burst.

Services on the node (``std_srvs/srv/Trigger``): ``~/pause``, ``~/resume``, ``~/toggle_paused``,
``~/play_next`` and ``~/is_paused`` (``success`` = paused). They are served while the player
waits, from the executor the caller gives. Topic remapping is rclpy's (``--ros-args -r
/from:=/to`` on the command line). The node and rclpy belong to the caller.
"""
from __future__ import annotations

import importlib
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from selfstab_ros.core import SelfStabError
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.bag import Log
from selfstab_ros.recording.playback import PlaybackClock
from selfstab_ros.recording.qos import parse_offered_qos
from selfstab_ros.recording.reader import Recording
from selfstab_ros.recording.records import ChannelInfo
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
    ack_waits: int = 0
    ack_timeouts: int = 0


@dataclass(frozen=True)
class PlayOptions:
    """How to play: rate, loops (<= 0: forever), window, pause, /clock, flow control."""

    rate: float = 1.0
    loops: int = 1
    topics: tuple[str, ...] | None = None
    start_offset: float = 0.0
    duration: float = 0.0
    start_paused: bool = False
    clock_hz: float = 0.0
    wait_for_subscribers: float = 0.0
    depth: int = 1000
    ack_every: int = 0
    ack_timeout: float = 5.0

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ConfigError(f'rate must be > 0, got {self.rate}')
        for name in ('start_offset', 'duration', 'clock_hz', 'wait_for_subscribers',
                     'ack_timeout'):
            if getattr(self, name) < 0:
                raise ConfigError(f'{name} must be >= 0, got {getattr(self, name)}')
        if self.depth < 1 or self.ack_every < 0:
            raise ConfigError(f'depth must be >= 1 and ack_every >= 0, got '
                                     f'{self.depth}, {self.ack_every}')


def message_class(type_name: str) -> Any:
    """Return the installed Python class of ``pkg/msg/Type``."""
    pkg, ns, typ = normalize_type_name(type_name).split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), typ)


def qos_for(channel: ChannelInfo, depth: int = 1000) -> Any:
    """The publisher QoS of a recorded channel: its recorded reliability and durability."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    qos = QoSProfile(depth=depth)  # type: ignore[no-untyped-call]
    try:
        offered = parse_offered_qos(channel.metadata.get('offered_qos_profiles', ''))
    except ConfigError:
        offered = []
    if offered:
        if all(p.reliability == 'best_effort' for p in offered):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == 'transient_local' for p in offered):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class Player:
    """Publishers, services and the play loop for one log on the caller's node."""

    def __init__(self, log: Recording | Log, node: Any, options: PlayOptions,
                 executor: Any = None) -> None:
        """Create a publisher per playable topic and the control services.

        Raises:
            ConfigError: nothing to play.

        """
        from rclpy.qos import HistoryPolicy, ReliabilityPolicy
        from std_srvs.srv import Trigger
        self.log = log
        self.node = node
        self.options = options
        self.executor = executor
        self.ids = log.select(list(options.topics) if options.topics is not None else None)
        self.pubs: dict[int, Any] = {}
        self.reliable: dict[int, bool] = {}
        self.skipped: list[str] = []
        for cid, ch in log.channels.items():
            if self.ids is not None and cid not in self.ids:
                continue
            if ch.message_encoding != 'cdr' or not ch.type:
                self.skipped.append(ch.topic)
                continue
            try:
                cls = message_class(ch.type)
            except (ImportError, AttributeError, SelfStabError) as exc:
                log.report.warn(f'{ch.topic}: type {ch.type!r} not installed, skipped ({exc})')
                self.skipped.append(ch.topic)
                continue
            qos = qos_for(ch, options.depth)
            self.reliable[cid] = qos.reliability == ReliabilityPolicy.RELIABLE
            if self.reliable[cid]:
                # keep every unacknowledged message: a burst waits in the publisher for a
                # subscriber whose queue is full instead of being dropped from a keep_last queue
                qos.history = HistoryPolicy.KEEP_ALL
            self.pubs[cid] = node.create_publisher(cls, ch.topic, qos)
        if not self.pubs:
            raise ConfigError(f'nothing to replay from {log.path}')
        self.clock_pub = None
        if options.clock_hz > 0:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        first = log.report.first_log_time or 0
        self.first = first + int(options.start_offset * 1e9)
        self.end = (self.first + int(options.duration * 1e9)) if options.duration > 0 else None
        self.clock = PlaybackClock.start(self.first, time.perf_counter(), rate=options.rate,
                                         paused=options.start_paused)
        self._services = [
            node.create_service(Trigger, '~/pause', self._srv(self._pause)),
            node.create_service(Trigger, '~/resume', self._srv(self._resume)),
            node.create_service(Trigger, '~/toggle_paused', self._srv(self._toggle)),
            node.create_service(Trigger, '~/play_next', self._srv(self._play_next)),
            node.create_service(Trigger, '~/is_paused', self._srv(
                lambda: (self.clock.paused, 'paused' if self.clock.paused else 'playing'))),
        ]
        self.ack_waits = 0
        self.ack_timeouts = 0

    # --- services ----------------------------------------------------------------------------

    @staticmethod
    def _srv(action: Any) -> Any:
        def callback(request: Any, response: Any) -> Any:
            response.success, response.message = action()
            return response
        return callback

    def _pause(self) -> tuple[bool, str]:
        changed = self.clock.pause(time.perf_counter())
        return changed, 'paused' if changed else 'already paused'

    def _resume(self) -> tuple[bool, str]:
        changed = self.clock.resume(time.perf_counter())
        return changed, 'resumed' if changed else 'not paused'

    def _toggle(self) -> tuple[bool, str]:
        return self._resume() if self.clock.paused else self._pause()

    def _play_next(self) -> tuple[bool, str]:
        granted = self.clock.request_step()
        return granted, 'next message released' if granted else 'only while paused'

    # --- the loop ----------------------------------------------------------------------------

    def _serve(self, timeout: float) -> None:
        """Serve service requests for up to ``timeout`` s (sleep if there is no executor)."""
        if self.executor is not None:
            self.executor.spin_once(timeout_sec=max(timeout, 0.0))
        elif timeout > 0:
            time.sleep(timeout)

    def _tick_clock(self, now: float, next_clock: float, log_time: int) -> float:
        """Publish /clock if a tick is due: the log time, held at the message ``log_time``."""
        if self.clock_pub is None or now < next_clock:
            return next_clock
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        t = self.clock.clock_time(now, log_time)
        self.clock_pub.publish(Clock(clock=Time(sec=t // 10**9, nanosec=t % 10**9)))
        return max(next_clock + 1.0 / self.options.clock_hz, now)

    def _wait_due(self, log_time: int, next_clock: float) -> float:
        """Block (serving services, ticking /clock) until the message is due or stepped."""
        while True:
            now = time.perf_counter()
            next_clock = self._tick_clock(now, next_clock, log_time)
            if self.clock.take_step(log_time):
                return next_clock
            due = self.clock.due(log_time)
            if due is not None and now >= due:
                return next_clock
            wake = 0.05 if due is None else min(due - now, 0.05)
            if self.clock_pub is not None:
                wake = min(wake, next_clock - now)
            self._serve(wake)

    def wait_for_subscribers(self) -> None:
        """Wait up to ``wait_for_subscribers`` s until every publisher is matched."""
        end = time.monotonic() + self.options.wait_for_subscribers
        while (any(p.get_subscription_count() == 0 for p in self.pubs.values())
               and time.monotonic() < end):
            self._serve(0.02)

    def _flow_control(self, cid: int) -> None:
        from rclpy.duration import Duration
        pub = self.pubs[cid]
        if not pub.get_subscription_count():
            return
        self.ack_waits += 1
        if not pub.wait_for_all_acked(Duration(nanoseconds=int(self.options.ack_timeout * 1e9))):
            self.ack_timeouts += 1

    def play(self) -> ReplayStats:
        """Play the log ``loops`` times (forever if <= 0) and return the statistics."""
        o = self.options
        counts = {self.log.channels[c].topic: 0 for c in self.pubs}
        since_ack = dict.fromkeys(self.pubs, 0)
        late_max, late_sum, n, loop = 0.0, 0.0, 0, 0
        topics = [self.log.channels[c].topic for c in self.pubs]
        last = self.end if self.end is not None else (self.log.report.last_log_time
                                                       or self.first)
        if o.wait_for_subscribers > 0:
            self.wait_for_subscribers()
        while o.loops <= 0 or loop < o.loops:
            if loop:
                self.clock = PlaybackClock.start(self.first, time.perf_counter(), rate=o.rate,
                                                 paused=self.clock.paused)
            elif not self.clock.paused:
                self.clock.anchor_log, self.clock.anchor_wall = self.first, time.perf_counter()
            next_clock = time.perf_counter()
            if isinstance(self.log, Log):
                stream = self.log.messages(topics, start_ns=self.first, end_ns=self.end)
            else:
                stream = (m for m in self.log.messages(topics, log_time_order=True)
                          if m.log_time >= self.first and (self.end is None
                                                           or m.log_time <= self.end))
            for m in stream:
                pub = self.pubs.get(m.channel_id)
                if pub is None:
                    continue
                next_clock = self._wait_due(m.log_time, next_clock)
                pub.publish(m.data)
                due = self.clock.due(m.log_time)
                if due is not None:
                    late = time.perf_counter() - due
                    late_max = max(late_max, late)
                    late_sum += late
                n += 1
                counts[self.log.channels[m.channel_id].topic] += 1
                if self.reliable[m.channel_id] and o.ack_every:
                    since_ack[m.channel_id] += 1
                    if since_ack[m.channel_id] >= o.ack_every:
                        since_ack[m.channel_id] = 0
                        self._flow_control(m.channel_id)
                elif self.executor is not None and n % 256 == 0:
                    self._serve(0.0)
            loop += 1
            if o.loops <= 0 or loop < o.loops:
                # keep the recorded gap structure across loops: wait out the last slot
                self._wait_due(last, next_clock)
        for cid in self.pubs:
            if self.reliable[cid]:
                self._flow_control(cid)
        return ReplayStats(n, counts, loop, late_max, late_sum / n if n else 0.0,
                           tuple(self.skipped), self.ack_waits, self.ack_timeouts)


def replay(recording: Recording | Log, node: Any, *, rate: float = 1.0, loops: int = 1,
           topics: Iterable[str] | None = None, clock_hz: float = 0.0,
           wait_for_subscribers: float = 0.0, executor: Any = None,
           **options: Any) -> ReplayStats:
    """Republish ``recording`` through ``node`` (see ``Player``; ``options``: ``PlayOptions``).

    Raises:
        ConfigError: an option is invalid, or nothing to publish.

    """
    opts = PlayOptions(rate=rate, loops=loops,
                       topics=tuple(topics) if topics is not None else None,
                       clock_hz=clock_hz, wait_for_subscribers=wait_for_subscribers, **options)
    return Player(recording, node, opts, executor).play()
