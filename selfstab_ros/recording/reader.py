"""Reading one MCAP file, ours or other tools' (rosbag2, Foxglove), including damaged ones.

A linear scan of the records: it needs no summary, so a file whose writer was SIGKILLed still
yields every complete chunk, and the ``ReadReport`` says what was lost. Every record, at top
level or inside a chunk, is parsed behind the same guard: a record that cannot be parsed is
skipped and reported as a *problem* naming the file, the byte offset and the record, and the
scan goes on. Problems make the report ``damaged`` (status ``DAMAGED``, never "complete"):

* an unreadable, truncated or unknown record, a chunk failing its CRC or decompression;
* a data-section or summary CRC mismatch, a Statistics record that disagrees with the data;
* a chunk whose messages lie outside the log-time range it claims (an unordered log: indexed
  readers would return messages out of order), a MessageIndex that disagrees with its chunk;
* a channel without its schema, messages on a channel never defined, a channel or schema
  redefined differently, a missing or malformed ``topic_type_hash``.

The scan is ``records.RecordParser``'s; ``Recording`` keeps what it found and reads the messages.
Only a file that is not MCAP at all raises ``CorruptRecordingError``. Other notes (a schema that
is not ``ros2msg``, a requested topic not in the file) are warnings that do not damage. For split
sets and rosbag2 bag folders, and log-time order across them, see ``bag.py`` (``open_log``).
Pure: no rclpy (decoding uses ``mcap-ros2-support``'s decoder on the file's schemas).
"""
from __future__ import annotations

import heapq
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from mcap.records import Channel, Message, Schema

from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.records import (
    ChannelInfo,
    RecordParser,
    Segment,
    open_for_reading,
    segment_messages,
)


class RecordedMessage(NamedTuple):
    """One message as stored: topic, times in ns, and its CDR bytes."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes
    channel_id: int
    sequence: int


class TopicSelection:
    """Topics by name and channel selection, for anything with ``channels``, ``report``, ``path``.

    Shared by :class:`Recording` (one file) and ``bag.Log`` (a split set or bag folder).
    """

    channels: dict[int, ChannelInfo]
    report: Any
    path: Path

    @property
    def topics(self) -> dict[str, ChannelInfo]:
        """Recorded topics by name."""
        return {c.topic: c for c in self.channels.values()}

    def select(self, topics: Iterable[str] | None) -> set[int] | None:
        """Return the channel ids of ``topics`` (None: all); warn about topics not present."""
        if topics is None:
            return None
        wanted = list(topics)
        by_name = self.topics
        missing = [t for t in wanted if t not in by_name]
        if missing:
            self.report.warn(f'topics not in {self.path.name}: {", ".join(missing)} '
                             f'(recorded: {", ".join(sorted(by_name)) or "none"})')
        return {by_name[t].id for t in wanted if t in by_name}


class Recording(TopicSelection):
    """An MCAP file opened for reading: scanned once for channels, counts and damage."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        """Open ``path`` and scan it once for channels, schemas, counts and damage.

        Raises:
            RecordingError: the file does not exist or cannot be read.
            CorruptRecordingError: the file is not MCAP (wrong magic, or empty).

        """
        self.path = Path(path)
        if self.path.is_dir():
            raise RecordingError(f'{self.path} is a folder, not one .mcap file: open a bag '
                                 'folder or a split set with bag.open_log')
        if not self.path.is_file():
            raise RecordingError(f'recording {self.path} does not exist')
        scan = RecordParser(self.path)
        scan.parse()
        self.report = scan.report
        self.channels: dict[int, ChannelInfo] = scan.catalog.channels
        self.library = scan.library
        self.profile = scan.profile
        self.segments: list[Segment] = scan.segments
        self.metadata: list[tuple[str, dict[str, str]]] = scan.catalog.metadata
        self._schemas: dict[int, Schema] = scan.catalog.schemas
        self._raw_channels: dict[int, Channel] = scan.catalog.raw_channels

    # --- reading messages --------------------------------------------------------------------

    def read_segment(self, fh: BinaryIO, segment: Segment) -> list[Message]:
        """Return the messages of one segment (a chunk or a run of top-level messages).

        Raises:
            CorruptRecordingError: the bytes no longer parse (the file changed after the scan).

        """
        return segment_messages(fh, segment, self.path)

    def _iter(self, channel_ids: set[int] | None, ordered: bool) -> Iterator[Message]:
        with open_for_reading(self.path) as fh:
            if not ordered:
                for seg in sorted(self.segments, key=lambda s: s.offset):
                    for m in self.read_segment(fh, seg):
                        if channel_ids is None or m.channel_id in channel_ids:
                            yield m
                return
            heap: list[tuple[int, int, Message]] = []
            k = 0
            for seg in sorted(self.segments, key=lambda s: (s.start, s.offset)):
                while heap and heap[0][0] < seg.start:
                    yield heapq.heappop(heap)[2]
                for m in self.read_segment(fh, seg):
                    if channel_ids is None or m.channel_id in channel_ids:
                        heapq.heappush(heap, (m.log_time, k, m))
                        k += 1
            while heap:
                yield heapq.heappop(heap)[2]

    # --- public ------------------------------------------------------------------------------

    @property
    def schemas(self) -> dict[int, Schema]:
        """The file's Schema records by id, as stored (first definition of each id)."""
        return dict(self._schemas)

    @property
    def raw_channels(self) -> dict[int, Channel]:
        """The file's Channel records by id, as stored (first definition of each id)."""
        return dict(self._raw_channels)

    def open_file(self) -> BinaryIO:
        """Open the file for ``read_segment``.

        Raises:
            RecordingError: the file cannot be read.

        """
        return open_for_reading(self.path)

    def messages(self, topics: Iterable[str] | None = None, *,
                 log_time_order: bool = False) -> Iterator[RecordedMessage]:
        """Yield the messages of ``topics`` (all when None), in file or log-time order.

        Log-time order is across all channels, ties in file order; memory holds the chunks
        whose time ranges overlap.
        """
        ids = self.select(topics)
        for rec in self._iter(ids, log_time_order):
            ch = self.channels.get(rec.channel_id)
            if ch is None:
                continue
            yield RecordedMessage(ch.topic, rec.log_time, rec.publish_time, rec.data,
                                  rec.channel_id, rec.sequence)

    def sequence_summary(self) -> dict[str, tuple[int, int, int]]:
        """For topics carrying our JSON ``seq``: ``(first seq, last seq, messages)`` each.

        ``last - first + 1 - messages`` messages are missing inside the recovered range (one
        publisher per topic assumed); what a crash lost comes after ``last``.
        """
        return sequence_summary(self.channels, self._iter(
            {c.id for c in self.channels.values() if c.type == 'std_msgs/msg/String'}, False))

    def decoder(self, topic: str) -> Callable[[bytes], Any] | None:
        """Return a function decoding one message of ``topic`` from the file's own schema.

        Returns None (and warns in the report) when the topic cannot be decoded.
        """
        return make_decoder(self.topics.get(topic), topic, self.path.name, self.report)


def sequence_summary(channels: dict[int, ChannelInfo],
                     messages: Iterable[Any]) -> dict[str, tuple[int, int, int]]:
    """``(first seq, last seq, count)`` per topic of the JSON messages in ``messages``."""
    from selfstab_ros.recording.counting import sequence_number
    found: dict[int, list[int]] = {}
    for rec in messages:
        if rec.channel_id not in channels:
            continue
        seq = sequence_number(rec.data)
        if seq is not None:
            entry = found.setdefault(rec.channel_id, [seq, seq, 0])
            entry[0], entry[1] = min(entry[0], seq), max(entry[1], seq)
            entry[2] += 1
    return {channels[c].topic: (v[0], v[1], v[2]) for c, v in found.items()}


def make_decoder(ch: ChannelInfo | None, topic: str, where: str,
                 report: Any) -> Callable[[bytes], Any] | None:
    """Return a CDR decoder for ``ch`` from its schema text, or None with a warning."""
    from mcap.records import Schema as McapSchema
    from mcap_ros2.decoder import DecoderFactory

    if ch is None:
        report.warn(f'topic {topic!r} is not in {where}')
        return None
    if ch.schema_encoding != 'ros2msg' or ch.message_encoding != 'cdr':
        report.warn(f'topic {topic!r} ({ch.schema_encoding or "no schema"}, '
                    f'{ch.message_encoding}) cannot be decoded as ROS 2 CDR')
        return None
    schema = McapSchema(id=1, name=ch.type, encoding='ros2msg',
                        data=ch.schema_text.encode('utf-8'))
    try:
        fn: Callable[[bytes], Any] | None = DecoderFactory().decoder_for('cdr', schema)
    except Exception as exc:  # noqa: BLE001 - a bad schema text must not crash a replay
        report.warn(f'topic {topic!r}: schema of {ch.type} unusable: {exc}')
        return None
    if fn is None:
        report.warn(f'topic {topic!r}: no CDR decoder for {ch.type}')
    return fn


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """Open an MCAP recording (see :class:`Recording`)."""
    return Recording(path)
