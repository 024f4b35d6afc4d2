"""A recorded log as the supervisor met it: arrivals in order, given to the arbiter as they come.

The one feeder of the offline what-if and of learning from logs:

* :func:`open_log_checked` opens a log (a ``.mcap``, a split set, a bag folder) under the one
  damage rule of the offline tools: a damaged log is refused unless ``allow_damaged``;
* :func:`match_topic` is the one rule that finds a topic in a log;
* :func:`arrivals` yields the chosen topics' messages decoded, in the order they reached the
  node, and (``tick_hz``) the watchdog's timer ticks between them. The arrival time of a
  message is its publish time when the log has genuine ones (the recorder writes the DDS
  source timestamp, which is the order the publishers sent in, while the recorder's own
  receive time lags by up to hundreds of ms under load), else its log time;
* :class:`ArbiterFeed` gives each arrival to the arbiter as the node does: ``now`` the
  arrival time, the input read by the node's own :class:`~selfstab_ros.supervisor.inputs.
  InputReader`, a stamp only for stamped types and the clock only with a nonzero stamp.

The node's ROS clock is not in the log: stamps are checked against the arrival time, unless
an input's stamps are on another clock altogether (more than an hour from it, e.g. sim time
from 0 against wall-clock log times), which is then said once and not replayed. Pure: no rclpy.
"""
from __future__ import annotations

import heapq
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any, NamedTuple

from selfstab_ros.recording.bag import Log, open_log
from selfstab_ros.recording.damage import DamagedLogError, check_damage
from selfstab_ros.supervisor.arbiter import Arbiter, Command
from selfstab_ros.supervisor.inputs import InputReader, NominalReading, StateReading

#: messages read ahead to tell whether a log's publish times are genuine
_PEEK = 2000
#: how far (log time) a message may lag behind another published after it and still be put
#: in publish order; a later one is yielded as it comes and counted
REORDER_HORIZON_NS = 5_000_000_000
#: a stamp this far from the arrival time is on another clock than the log
OTHER_EPOCH_NS = 3_600_000_000_000


def open_log_checked(path: str | os.PathLike[str], allow_damaged: bool = False) -> Log:
    """Open a log for analysis: refuse a damaged one unless ``allow_damaged``.

    With ``allow_damaged`` the problems stay in ``log.report.problems`` for the caller's
    warnings.

    Raises:
        DamagedLogError: one line naming the log, how many problems and the first.
        RecordingError: the log cannot be read at all (CorruptRecordingError: not MCAP).

    """
    log = open_log(path)
    if log.report.damaged:
        check_damage(path, list(log.report.problems) or ['see selfstab replay --info'],
                     allow_damaged)
    return log


def log_problems(log: Log) -> list[str]:
    """Return the log's damage problems, then its warnings, each once."""
    out = list(log.report.problems)
    out += [w for w in log.report.warnings if w not in out]
    return out


def match_topic(topics: Iterable[str], name: str) -> str | None:
    """Return the recorded topic for ``name``: exact, ``/name``, or a unique ``.../name``.

    ``odom``, ``/odom`` and ``robot/odom`` all find ``/robot/odom`` when no other topic ends
    in ``/odom``; an ambiguous or absent name finds nothing.
    """
    recorded = list(topics)
    if name in recorded:
        return name
    if f'/{name}' in recorded:
        return f'/{name}'
    tail = '/' + name.strip('/')
    found = [t for t in recorded if t.endswith(tail)]
    return found[0] if len(found) == 1 else None


class Arrival(NamedTuple):
    """One message (or a timer tick) as it reached the node.

    ``time``: the arrival time (ns; publish time when genuine, else log time); ``role``: what
    the topic is to the supervisor (``state``, ``nominal``, ``cmd``, ...; ``tick`` for a
    timer tick); ``message``: the decoded message (None for a tick); ``log_time``: the
    recorder's receive time.
    """

    time: int
    role: str
    message: Any
    log_time: int
    topic: str


def genuine_publish_times(log: Log, topics: Sequence[str]) -> bool:
    """Whether the log's publish times are real send times (not a copy of the log time, not 0).

    Judged on the first messages of ``topics``: genuine when every publish time is set and
    some differ from their log times (a writer that has no send time writes the log time).
    """
    seen = differ = 0
    for m in log.messages(list(topics)):
        if m.publish_time <= 0:
            return False
        differ += m.publish_time != m.log_time
        seen += 1
        if seen >= _PEEK:
            break
    return differ > 0


def arrivals(log: Log, roles: Mapping[str, str], *, by_publish_time: bool | None = None,
             tick_hz: float = 0.0, stats: dict[str, int] | None = None) -> Iterator[Arrival]:
    """Yield the messages of ``roles`` (topic -> role) decoded, in arrival order.

    ``by_publish_time``: order and time by publish time (None: when the log's are genuine).
    ``tick_hz`` > 0: also a ``tick`` every 1/tick_hz s from the first arrival, before the
    messages that arrive at or after it. ``stats`` counts ``undecodable`` messages (skipped
    with a warning on the log's report) and ``late`` ones (lagging more than
    :data:`REORDER_HORIZON_NS`, yielded as they came).
    """
    counts = stats if stats is not None else {}
    counts.setdefault('undecodable', 0)
    counts.setdefault('late', 0)
    topics = list(roles)
    if by_publish_time is None:
        by_publish_time = genuine_publish_times(log, topics)
    decoders = {t: log.decoder(t) for t in topics}
    period = int(round(1e9 / tick_hz)) if tick_hz > 0 else 0
    next_tick: int | None = None
    last = None

    def ordered() -> Iterator[tuple[int, int, Any]]:
        if not by_publish_time:
            for m in log.messages(topics):
                yield m.log_time, m.log_time, m
            return
        heap: list[tuple[int, int, int, Any]] = []
        n = 0
        for m in log.messages(topics):
            heapq.heappush(heap, (m.publish_time, m.log_time, n, m))
            n += 1
            while heap and heap[0][1] < m.log_time - REORDER_HORIZON_NS:
                t, lt, _, head = heapq.heappop(heap)
                yield t, lt, head
        while heap:
            t, lt, _, head = heapq.heappop(heap)
            yield t, lt, head

    for t, log_time, m in ordered():
        if last is not None and t < last:
            counts['late'] += 1
            t = last  # the arbiter's clock does not go back for one late message
        last = t
        if period:
            if next_tick is None:
                next_tick = t + period
            while next_tick <= t:
                yield Arrival(next_tick, 'tick', None, next_tick, '')
                next_tick += period
        decode = decoders[m.topic]
        if decode is None:
            continue
        try:
            msg = decode(m.data)
        except Exception as exc:  # noqa: BLE001 -- a message the node could not have taken
            counts['undecodable'] += 1
            if counts['undecodable'] <= 3:
                log.report.warn(f'{m.topic}: undecodable message skipped ({exc})')
            continue
        yield Arrival(t, roles[m.topic], msg, log_time, m.topic)


class ArbiterFeed:
    """Gives arrivals to an arbiter as the node gives it its inputs (module docstring).

    Attributes:
        arbiter: the arbiter fed.
        inputs: the node's reading of its inputs.
        warnings: what was said about the stamps (once per input).

    """

    def __init__(self, arbiter: Arbiter, inputs: InputReader) -> None:
        """Feed ``arbiter``, reading inputs with ``inputs``."""
        self.arbiter = arbiter
        self.inputs = inputs
        self.warnings: list[str] = []
        self._other_clock: dict[str, bool] = {}

    def _clock(self, what: str, stamp: int | None, now: int) -> int | None:
        if not stamp:
            return None  # the node reads its clock only for a nonzero stamp
        other = self._other_clock.get(what)
        if other is None:
            other = self._other_clock[what] = abs(stamp - now) > OTHER_EPOCH_NS
            if other:
                self.warnings.append(
                    f'{what} stamps are on another clock than the log ({stamp / 1e9:.3f} s '
                    f'against {now / 1e9:.3f} s at the first): their order is checked, not '
                    'how far ahead of the node clock they were (not in the log)')
        return None if other else now

    def state(self, now: int, msg: Any) -> tuple[Command | None, StateReading]:
        """Give a state message; return the command due and how it was read."""
        reading = self.inputs.state(msg)
        return self.arbiter.on_state(
            now, reading.state, error=reading.error, stamp_ns=reading.stamp_ns,
            clock_ns=self._clock('state', reading.stamp_ns, now)), reading

    def nominal(self, now: int, msg: Any) -> tuple[Command | None, NominalReading]:
        """Give a nominal message; return the command due and how it was read."""
        reading = self.inputs.nominal(msg)
        return self.arbiter.on_nominal(
            now, reading.action, error=reading.error, payload=reading.payload,
            stamp_ns=reading.stamp_ns,
            clock_ns=self._clock('nominal', reading.stamp_ns, now)), reading

    def given_nominal(self, now: int) -> Command | None:
        """No nominal was recorded: the policy's command is taken as given (no action's)."""
        return self.arbiter.on_nominal(now, None, payload=None)

    def tick(self, now: int) -> Command | None:
        """The node's timer fired."""
        return self.arbiter.tick(now)


__all__ = ['REORDER_HORIZON_NS', 'Arrival', 'ArbiterFeed', 'DamagedLogError', 'arrivals',
           'genuine_publish_times', 'log_problems', 'match_topic', 'open_log_checked']
