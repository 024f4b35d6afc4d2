"""Reading MCAP recordings, ours or other tools' (rosbag2, Foxglove), including damaged ones.

A linear scan of the records, chunk by chunk: it needs no summary, so a file whose writer was
SIGKILLed still yields every complete chunk, and the ``ReadReport`` says what was lost. Problems
never crash the reader: a file that is not MCAP raises ``CorruptRecordingError``; a truncated
tail, a chunk that fails its CRC or decompression, a channel whose schema is unknown or not
``ros2msg``, a requested topic that is not in the file: a warning in the report, and the rest
is read. Pure: no rclpy (decoding uses ``mcap-ros2-support``'s decoder on the file's schemas).
"""
from __future__ import annotations

import os
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.stream_reader import breakup_chunk

from selfstab_ros.recording.errors import CorruptRecordingError, RecordingError
from selfstab_ros.recording.writer import START_METADATA

MAGIC = b'\x89MCAP0\r\n'
_HEADER = struct.Struct('<BQ')


class RecordedMessage(NamedTuple):
    """One message as stored: topic, times in ns, and its CDR bytes."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes
    channel_id: int
    sequence: int


@dataclass(frozen=True)
class ChannelInfo:
    """A recorded topic: name, type, encodings, schema text and channel metadata."""

    id: int
    topic: str
    type: str
    message_encoding: str
    schema_encoding: str
    schema_text: str
    metadata: dict[str, str]


@dataclass
class ReadReport:
    """What a scan found: completeness, chunks, messages, and every problem met."""

    path: Path
    size: int = 0
    complete: bool = False
    chunks: int = 0
    bad_chunks: int = 0
    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    statistics_messages: int | None = None
    readable_bytes: int = 0
    lost_bytes: int = 0
    first_log_time: int | None = None
    last_log_time: int | None = None
    flush_interval: float | None = None
    warnings: list[str] = field(default_factory=list)

    def warn(self, text: str) -> None:
        """Add a warning once."""
        if text not in self.warnings:
            self.warnings.append(text)

    def describe(self) -> str:
        """Return a human-readable account, saying how much was lost if anything was."""
        lines = [f'{self.path}: {self.messages} messages in {self.chunks} chunks, '
                 f'{self.size} bytes, ' + ('complete (summary and footer present)'
                                           if self.complete else 'INCOMPLETE')]
        if self.first_log_time is not None and self.last_log_time is not None:
            lines.append(f'  log time {self.first_log_time} .. {self.last_log_time} ns '
                         f'({(self.last_log_time - self.first_log_time) / 1e9:.3f} s)')
        for topic, n in sorted(self.per_topic.items()):
            lines.append(f'  {topic}: {n}')
        if not self.complete:
            lost = (f'  recovered every complete chunk; {self.lost_bytes} trailing bytes '
                    'unreadable (an unfinished record)' if self.lost_bytes else
                    '  recovered every complete chunk; the file ends at a record boundary')
            lines.append(lost)
            if self.flush_interval:
                lines.append(f'  the writer flushed at least every {self.flush_interval:g} s: '
                             f'messages received in the last {self.flush_interval:g} s before '
                             'the writer stopped (after the last recovered log time) are lost')
            else:
                lines.append("  messages still in the writer's open chunk are lost")
        if self.statistics_messages is not None and self.statistics_messages != self.messages:
            lines.append(f'  Statistics record says {self.statistics_messages} messages')
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def _stream(data: bytes) -> ReadDataStream:
    return ReadDataStream(BytesIO(data))


class Recording:
    """An MCAP file opened for reading; scanning is lazy and repeatable."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        """Open ``path`` and scan it once for channels, schemas and counts.

        Raises:
            RecordingError: the file does not exist or cannot be read.
            CorruptRecordingError: the file is not MCAP (wrong magic).

        """
        self.path = Path(path)
        if not self.path.is_file():
            raise RecordingError(f'recording {self.path} does not exist')
        self.channels: dict[int, ChannelInfo] = {}
        self.report = ReadReport(self.path)
        for _ in self._scan(want_messages=False, report=self.report):
            pass

    # --- scanning ----------------------------------------------------------------------------

    def _open(self) -> BinaryIO:
        try:
            return open(self.path, 'rb')  # noqa: SIM115
        except OSError as exc:
            raise RecordingError(f'cannot read recording {self.path}: {exc}') from None

    def _scan(self, *, want_messages: bool, report: ReadReport | None = None,
              channel_ids: set[int] | None = None) -> Iterator[Message]:
        schemas: dict[int, Schema] = {}
        with self._open() as fh:
            size = os.fstat(fh.fileno()).st_size
            if report is not None:
                report.size = size
            magic = fh.read(len(MAGIC))
            if magic != MAGIC:
                raise CorruptRecordingError(
                    f'{self.path} is not an MCAP file (starts with {magic[:8]!r}, expected '
                    f'{MAGIC!r})' if magic else f'{self.path} is empty, not an MCAP file')
            pos = len(MAGIC)
            while True:
                head = fh.read(_HEADER.size)
                if len(head) < _HEADER.size:
                    if report is not None and head:
                        report.lost_bytes = size - pos
                        report.warn(f'file ends inside a record header at byte {pos}')
                    break
                opcode, length = _HEADER.unpack(head)
                if pos + _HEADER.size + length > size:
                    if report is not None:
                        report.lost_bytes = size - pos
                        report.warn(
                            f'truncated: record (opcode 0x{opcode:02x}) at byte {pos} claims '
                            f'{length} bytes, only {size - pos - _HEADER.size} remain')
                    break
                if opcode in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE,
                              Opcode.METADATA, Opcode.STATISTICS):
                    body = fh.read(length)
                else:
                    fh.seek(length, 1)
                    body = b''
                pos += _HEADER.size + length
                if opcode == Opcode.FOOTER:
                    if report is not None:
                        tail = fh.read(len(MAGIC))
                        report.complete = tail == MAGIC
                        if not report.complete:
                            report.warn('footer present but the closing magic is missing')
                    break
                records: Iterable[Any]
                if opcode == Opcode.CHUNK:
                    try:
                        chunk = Chunk.read(_stream(body))
                        if not want_messages and report is None:
                            continue
                        records = breakup_chunk(chunk, validate_crc=True)
                    except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad chunk
                        if report is not None:
                            report.bad_chunks += 1
                            report.warn(f'chunk at byte {pos - length - _HEADER.size} '
                                        f'skipped: {type(exc).__name__}: {exc}')
                        continue
                    if report is not None:
                        report.chunks += 1
                elif opcode == Opcode.SCHEMA:
                    records = [Schema.read(_stream(body))]
                elif opcode == Opcode.CHANNEL:
                    records = [Channel.read(_stream(body))]
                elif opcode == Opcode.MESSAGE:
                    records = [Message.read(_stream(body), length)]
                elif opcode == Opcode.METADATA:
                    if report is not None:
                        self._note_metadata(Metadata.read(_stream(body)), report)
                    continue
                elif opcode == Opcode.STATISTICS:
                    if report is not None:
                        report.statistics_messages = Statistics.read(_stream(body)).message_count
                    continue
                else:
                    continue
                if report is not None:
                    report.readable_bytes = pos
                for rec in records:
                    if isinstance(rec, Message):
                        if report is not None:
                            self._count(rec, report)
                        if want_messages and (channel_ids is None
                                              or rec.channel_id in channel_ids):
                            yield rec
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel) and rec.id not in self.channels:
                        self._add_channel(rec, schemas, report)

    def _note_metadata(self, meta: Metadata, report: ReadReport) -> None:
        if meta.name == START_METADATA:
            try:
                report.flush_interval = float(meta.metadata.get('flush_interval', ''))
            except ValueError:
                report.warn(f'unreadable {START_METADATA} metadata: {meta.metadata!r}')

    def _count(self, rec: Message, report: ReadReport) -> None:
        report.messages += 1
        ch = self.channels.get(rec.channel_id)
        topic = ch.topic if ch else f'<channel {rec.channel_id}>'
        report.per_topic[topic] = report.per_topic.get(topic, 0) + 1
        if ch is None:
            report.warn(f'messages on channel {rec.channel_id}, which has no channel record')
        t = rec.log_time
        if report.first_log_time is None or t < report.first_log_time:
            report.first_log_time = t
        if report.last_log_time is None or t > report.last_log_time:
            report.last_log_time = t

    def _add_channel(self, ch: Channel, schemas: dict[int, Schema],
                     report: ReadReport | None) -> None:
        schema = schemas.get(ch.schema_id)
        if schema is None and report is not None:
            report.warn(f'topic {ch.topic!r}: schema {ch.schema_id} is missing; its messages '
                        'can be republished but not decoded')
        elif schema is not None and schema.encoding != 'ros2msg' and report is not None:
            report.warn(f'topic {ch.topic!r}: schema encoding {schema.encoding!r} is not '
                        'ros2msg; its messages are not decoded')
        if ch.message_encoding != 'cdr' and report is not None:
            report.warn(f'topic {ch.topic!r}: message encoding {ch.message_encoding!r} is not '
                        'cdr; skipped for replay and what-if')
        self.channels[ch.id] = ChannelInfo(
            ch.id, ch.topic, schema.name if schema else '', ch.message_encoding,
            schema.encoding if schema else '',
            schema.data.decode('utf-8', 'replace') if schema else '', dict(ch.metadata))

    # --- public ------------------------------------------------------------------------------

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

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
        """Yield the messages of ``topics`` (all when None) in file order."""
        ids = self.select(topics)
        for rec in self._scan(want_messages=True, channel_ids=ids):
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
        from selfstab_ros.recording.counting import sequence_number
        json_ids = {c.id for c in self.channels.values() if c.type == 'std_msgs/msg/String'}
        found: dict[int, list[int]] = {}
        for rec in self._scan(want_messages=True, channel_ids=json_ids):
            seq = sequence_number(rec.data)
            if seq is not None:
                entry = found.setdefault(rec.channel_id, [seq, seq, 0])
                entry[0], entry[1] = min(entry[0], seq), max(entry[1], seq)
                entry[2] += 1
        return {self.channels[c].topic: (v[0], v[1], v[2]) for c, v in found.items()}

    def decoder(self, topic: str) -> Callable[[bytes], Any] | None:
        """Return a function decoding one message of ``topic`` from the file's own schema.

        Returns None (and warns in the report) when the topic cannot be decoded.
        """
        from mcap.records import Schema as McapSchema
        from mcap_ros2.decoder import DecoderFactory

        ch = self.topics.get(topic)
        if ch is None:
            self.report.warn(f'topic {topic!r} is not in {self.path.name}')
            return None
        if ch.schema_encoding != 'ros2msg' or ch.message_encoding != 'cdr':
            self.report.warn(f'topic {topic!r} ({ch.schema_encoding or "no schema"}, '
                             f'{ch.message_encoding}) cannot be decoded as ROS 2 CDR')
            return None
        schema = McapSchema(id=1, name=ch.type, encoding='ros2msg',
                            data=ch.schema_text.encode('utf-8'))
        try:
            fn = DecoderFactory().decoder_for('cdr', schema)
        except Exception as exc:  # noqa: BLE001 - a bad schema text must not crash a replay
            self.report.warn(f'topic {topic!r}: schema of {ch.type} unusable: {exc}')
            return None
        return fn


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """Open an MCAP recording (see :class:`Recording`)."""
    return Recording(path)
