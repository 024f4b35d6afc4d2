"""The MCAP record parser: one linear scan of a file's records, damage reported, not raised.

``RecordParser(path).parse()`` reads every record once, at top level or inside a chunk, each
behind the same guard: what cannot be parsed is a *problem* in the ``ReadReport`` naming the file,
the byte offset and the record, and the scan goes on (the damage it detects:
``reader.py``'s module docstring). What the file defines (schemas, channels, metadata) is kept
and checked by its ``Catalog``; where the messages are (chunks and runs of top-level messages) is
its list of ``Segment``s. ``reader.Recording`` builds on it to read the messages. Pure: no rclpy.
"""
from __future__ import annotations

import os
import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import get_chunk_data_stream

from selfstab_ros.recording.errors import CorruptRecordingError, RecordingError
from selfstab_ros.recording.writer import (
    LIBRARY,
    METADATA_CRC_KEY,
    START_METADATA,
    metadata_crc,
)

MAGIC = b'\x89MCAP0\r\n'
_HEADER = struct.Struct('<BQ')
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_OPCODE_NAMES = {int(o): o.name.title().replace('_', '') for o in Opcode}
#: channel metadata keys rosbag2 and this package write
KNOWN_CHANNEL_KEYS = ('offered_qos_profiles', 'topic_type_hash')
_TYPE_HASH = re.compile(r'^RIHS01_[0-9a-f]{64}$')
_INDEX_OPCODES = (Opcode.MESSAGE_INDEX,)
#: a chunk claiming more is damaged (rosbag2 and this package write a few MiB)
MAX_CHUNK_BYTES = 1 << 30
#: problems kept in the report (the rest are counted)
MAX_PROBLEMS = 100


def opcode_name(opcode: int) -> str:
    """Return the MCAP record name of ``opcode`` (``Chunk``), or ``opcode 0x..`` if unknown."""
    return _OPCODE_NAMES.get(opcode, f'opcode 0x{opcode:02x}')


def where(path: Path, offset: int, opcode: int) -> str:
    """Return ``<file>: byte <offset>: <Record> record`` for messages."""
    return f'{path.name}: byte {offset}: {opcode_name(opcode)} record'


def open_for_reading(path: Path) -> BinaryIO:
    """Open ``path`` for reading.

    Raises:
        RecordingError: the file cannot be read.

    """
    try:
        return open(path, 'rb')  # noqa: SIM115
    except OSError as exc:
        raise RecordingError(f'cannot read recording {path}: {exc}') from None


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


class Segment(NamedTuple):
    """Where messages are: a chunk (``records`` 0) or ``records`` top-level Message records."""

    start: int
    end: int
    offset: int
    records: int


@dataclass
class ReadReport:
    """What a scan found: completeness, chunks, messages, and every problem met.

    ``complete``: the file has its summary, footer and closing magic (the writer finished).
    ``problems``: damage (see the module docstring); each is also in ``warnings``, which holds
    every note. ``damaged`` is true when there is any problem; ``status`` is ``DAMAGED``,
    ``complete`` or ``INCOMPLETE`` (a killed writer: every complete chunk recovered, no damage).
    """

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
    problems: list[str] = field(default_factory=list)
    more_problems: int = 0
    recorder_status: str = ''

    def warn(self, text: str) -> None:
        """Add a warning once."""
        if text not in self.warnings:
            self.warnings.append(text)

    def problem(self, text: str) -> None:
        """Add a problem (damage) once; it is a warning too."""
        if text in self.problems:
            return
        if len(self.problems) >= MAX_PROBLEMS:
            self.more_problems += 1
            return
        self.problems.append(text)
        self.warn(text)

    @property
    def damaged(self) -> bool:
        """Whether any problem was found (the data read may be wrong or incomplete)."""
        return bool(self.problems) or self.more_problems > 0

    @property
    def status(self) -> str:
        """``DAMAGED``, ``complete`` or ``INCOMPLETE``."""
        if self.damaged:
            return 'DAMAGED'
        return 'complete' if self.complete else 'INCOMPLETE'

    def describe(self) -> str:
        """Return a human-readable account, saying how much was lost if anything was."""
        status = {'complete': 'complete (summary and footer present)'}.get(
            self.status, self.status)
        lines = [f'{self.path}: {self.messages} messages in {self.chunks} chunks, '
                 f'{self.size} bytes, {status}']
        if self.first_log_time is not None and self.last_log_time is not None:
            lines.append(f'  log time {self.first_log_time} .. {self.last_log_time} ns '
                         f'({(self.last_log_time - self.first_log_time) / 1e9:.3f} s)')
        for topic, n in sorted(self.per_topic.items()):
            lines.append(f'  {topic}: {n}')
        if self.damaged:
            lines.append(f'  {len(self.problems) + self.more_problems} problem(s): what is read '
                         'may be incomplete or wrong (the problems are listed below)')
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
        lines += [f'  {"DAMAGE" if w in self.problems else "warning"}: {w}'
                  for w in self.warnings]
        if self.more_problems:
            lines.append(f'  DAMAGE: {self.more_problems} more problems not listed')
        return '\n'.join(lines)

def _stream(data: bytes) -> ReadDataStream:
    return ReadDataStream(BytesIO(data))


def _close_to(key: str, known: str) -> bool:
    """Whether ``key`` looks like a damaged ``known`` (same length, at most 2 bytes differ)."""
    return len(key) == len(known) and sum(a != b for a, b in zip(key, known)) <= 2


class _Summary:
    """What the summary section says, compared with the data section at the end of a scan."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.statistics: Statistics | None = None
        self.chunk_indexes: list[ChunkIndex] = []

def chunk_records(chunk: Chunk) -> Iterator[tuple[int, Any]]:
    """Yield ``(offset in chunk, record)``; raise on any damage inside the chunk."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise CorruptRecordingError(
            f'uncompressed_size {chunk.uncompressed_size} is beyond {MAX_CHUNK_BYTES}')
    if chunk.compression not in ('', 'zstd', 'lz4'):
        raise CorruptRecordingError(f'unknown compression {chunk.compression!r}')
    stream, length = get_chunk_data_stream(chunk, validate_crc=True)
    if length != chunk.uncompressed_size:
        raise CorruptRecordingError(
            f'uncompressed {length} bytes, the chunk says {chunk.uncompressed_size}')
    while stream.count < length:
        at = stream.count
        if length - at < _HEADER.size:
            raise CorruptRecordingError(f'{length - at} stray bytes at chunk offset {at}')
        opcode = stream.read1()
        rec_len = stream.read8()
        if rec_len > length - stream.count:
            raise CorruptRecordingError(
                f'{opcode_name(opcode)} at chunk offset {at} claims {rec_len} bytes, '
                f'{length - stream.count} remain')
        body = stream.read(rec_len)
        if opcode == Opcode.MESSAGE:
            if rec_len < _MESSAGE_FIXED:
                raise CorruptRecordingError(f'Message at chunk offset {at} too short')
            yield at, Message.read(_stream(body), rec_len)
        elif opcode == Opcode.SCHEMA:
            yield at, Schema.read(_stream(body))
        elif opcode == Opcode.CHANNEL:
            yield at, Channel.read(_stream(body))
        else:
            raise CorruptRecordingError(
                f'{opcode_name(opcode)} at chunk offset {at}: not a chunk record')


def segment_messages(fh: BinaryIO, segment: Segment, path: Path) -> list[Message]:
    """Return the messages of one segment of the file ``path`` open as ``fh``.

    Raises:
        CorruptRecordingError: the bytes no longer parse (the file changed after the scan).

    """
    fh.seek(segment.offset)
    out: list[Message] = []
    try:
        for _ in range(segment.records or 1):
            opcode, length = _HEADER.unpack(fh.read(_HEADER.size))
            body = fh.read(length)
            if opcode == Opcode.MESSAGE:
                out.append(Message.read(_stream(body), length))
            else:
                chunk = Chunk.read(_stream(body))
                out.extend(r for _, r in chunk_records(chunk)
                           if isinstance(r, Message))
    except Exception as exc:  # noqa: BLE001 - the scan read it; a change since is an error
        raise CorruptRecordingError(
            f'{where(path, segment.offset, Opcode.CHUNK)}: no longer readable '
            f'({type(exc).__name__}: {exc}); was the file changed?') from None
    return out


class Catalog:
    """What a file defines, checked as it is met: schemas, channels and metadata records.

    ``schemas`` and ``raw_channels`` hold each id's first definition as stored, ``channels``
    the readable topics (``ChannelInfo``), ``channel_counts`` the messages seen per channel.
    """

    def __init__(self, path: Path, report: ReadReport) -> None:
        """Start empty; problems go to ``report``."""
        self.path = path
        self.report = report
        self.schemas: dict[int, Schema] = {}
        self.raw_channels: dict[int, Channel] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.channel_counts: dict[int, int] = {}
        self.unknown_channels: set[int] = set()
        self.metadata: list[tuple[str, dict[str, str]]] = []

    def _where(self, offset: int, opcode: int) -> str:
        return where(self.path, offset, opcode)

    def check_metadata_crc(self, meta: Metadata, offset: int, body: bytes) -> None:
        """Report a Metadata record whose CRC entry is damaged or does not match."""
        where = self._where(offset, Opcode.METADATA)
        stated = meta.metadata.get(METADATA_CRC_KEY)
        if stated is None:
            near = [k for k in meta.metadata if _close_to(k, METADATA_CRC_KEY)]
            if near:
                self.report.problem(f'{where} {meta.name!r}: key {near[0]!r} is a damaged '
                                    f'{METADATA_CRC_KEY!r}')
            elif METADATA_CRC_KEY.encode() in body:
                self.report.problem(f'{where} {meta.name!r}: its entries do not parse as '
                                    'written (a damaged length)')
            return
        if stated != metadata_crc(meta.name, meta.metadata):
            self.report.problem(f'{where} {meta.name!r}: its {METADATA_CRC_KEY} does not match '
                                'its contents')

    def note_metadata(self, meta: Metadata) -> None:
        """Keep what the report states from our own metadata records."""
        if meta.name == START_METADATA:
            try:
                self.report.flush_interval = float(meta.metadata.get('flush_interval', ''))
            except ValueError:
                self.report.warn(f'unreadable {START_METADATA} metadata: {meta.metadata!r}')
        elif meta.name == 'selfstab_recorder_status':
            self.report.recorder_status = meta.metadata.get('summary', '')

    def count(self, rec: Message, offset: int) -> None:
        """Count a message (report, per topic, per channel); report an undefined channel."""
        report = self.report
        report.messages += 1
        ch = self.channels.get(rec.channel_id)
        topic = ch.topic if ch else f'<channel {rec.channel_id}>'
        report.per_topic[topic] = report.per_topic.get(topic, 0) + 1
        self.channel_counts[rec.channel_id] = self.channel_counts.get(rec.channel_id, 0) + 1
        if ch is None and rec.channel_id not in self.unknown_channels:
            self.unknown_channels.add(rec.channel_id)
            report.problem(f'{self._where(offset, Opcode.MESSAGE)}: messages on channel '
                           f'{rec.channel_id}, which has no Channel record before them')
        t = rec.log_time
        if report.first_log_time is None or t < report.first_log_time:
            report.first_log_time = t
        if report.last_log_time is None or t > report.last_log_time:
            report.last_log_time = t

    def add_schema(self, schema: Schema, offset: int) -> None:
        """Keep a Schema record's first definition; report a reserved id or a redefinition."""
        old = self.schemas.get(schema.id)
        if old is not None:
            if (old.name, old.encoding, old.data) != (schema.name, schema.encoding, schema.data):
                self.report.problem(f'{self._where(offset, Opcode.SCHEMA)}: schema {schema.id} '
                                    f'redefined differently ({old.name!r}, {schema.name!r})')
            return
        if schema.id == 0:
            self.report.problem(f'{self._where(offset, Opcode.SCHEMA)}: schema id 0 is '
                                'reserved for "no schema"')
            return
        self.schemas[schema.id] = schema

    def add_channel(self, ch: Channel, offset: int) -> None:
        """Keep a Channel record's first definition and its ChannelInfo; report damage."""
        report = self.report
        old = self.raw_channels.get(ch.id)
        if old is not None:
            if (old.topic, old.schema_id, old.message_encoding, old.metadata) != (
                    ch.topic, ch.schema_id, ch.message_encoding, ch.metadata):
                report.problem(f'{self._where(offset, Opcode.CHANNEL)}: channel {ch.id} '
                               f'redefined differently ({old.topic!r}, {ch.topic!r})')
            return
        self.raw_channels[ch.id] = ch
        where = self._where(offset, Opcode.CHANNEL)
        schema = self.schemas.get(ch.schema_id)
        if schema is None and ch.schema_id != 0:
            report.problem(f'{where}: topic {ch.topic!r}: schema {ch.schema_id} is missing; '
                           'its messages can be republished but not decoded')
        elif schema is None:
            report.warn(f'topic {ch.topic!r}: schema 0 is missing (none given); its messages '
                        'can be republished but not decoded')
        elif schema.encoding != 'ros2msg':
            report.warn(f'topic {ch.topic!r}: schema encoding {schema.encoding!r} is not '
                        'ros2msg; its messages are not decoded')
        if ch.message_encoding != 'cdr':
            report.warn(f'topic {ch.topic!r}: message encoding {ch.message_encoding!r} is not '
                        'cdr; skipped for replay and what-if')
        for key in ch.metadata:
            if key in KNOWN_CHANNEL_KEYS:
                continue
            near = [k for k in KNOWN_CHANNEL_KEYS if _close_to(key, k)]
            if near:
                report.problem(f'{where}: topic {ch.topic!r}: metadata key {key!r} is a '
                               f'damaged {near[0]!r}')
        type_hash = ch.metadata.get('topic_type_hash')
        if type_hash and not _TYPE_HASH.match(type_hash):
            report.problem(f'{where}: topic {ch.topic!r}: topic_type_hash {type_hash!r} is not '
                           'an RIHS01 hash')
        self.channels[ch.id] = ChannelInfo(
            ch.id, ch.topic, schema.name if schema else '', ch.message_encoding,
            schema.encoding if schema else '',
            schema.data.decode('utf-8', 'replace') if schema else '', dict(ch.metadata))

    def check_type_hashes(self, library: str) -> None:
        """Report channels without the topic_type_hash their writer (``library``) records."""
        ros2 = [c for c in self.raw_channels.values() if c.message_encoding == 'cdr']
        hashed = [c for c in ros2 if c.metadata.get('topic_type_hash')]
        # rosbag2 (Jazzy) and this package write a hash on every channel; rosbags writes none.
        # Missing on some channels only, or on a file of ours: a key was lost (damage).
        if hashed or library == LIBRARY:
            for c in ros2:
                if not c.metadata.get('topic_type_hash'):
                    self.report.problem(f'{self.path.name}: channel {c.id} ({c.topic!r}) has '
                                        'no topic_type_hash while the writer records them')


    def check_summary(self, summary: _Summary, chunk_offsets: set[int]) -> None:
        """Compare what the summary section says with what the data section held."""
        r = self.report
        name = self.path.name
        for sid, schema in summary.schemas.items():
            old = self.schemas.get(sid)
            if old is None:
                self.schemas[sid] = schema
            elif (old.name, old.encoding, old.data) != (schema.name, schema.encoding,
                                                        schema.data):
                r.problem(f"{name}: summary Schema {sid} differs from the data section's")
        for cid, ch in summary.channels.items():
            known = self.raw_channels.get(cid)
            if known is None:
                self.add_channel(ch, -1)
            elif (known.topic, known.schema_id, known.message_encoding, known.metadata) != (
                    ch.topic, ch.schema_id, ch.message_encoding, ch.metadata):
                r.problem(f'{name}: summary Channel {cid} ({ch.topic!r}) differs from the data '
                          "section's")
        stats = summary.statistics
        if stats is not None:
            if stats.message_count != r.messages:
                r.problem(f'{name}: Statistics says {stats.message_count} messages, '
                          f'{r.messages} were read')
            for cid, n in stats.channel_message_counts.items():
                got = self.channel_counts.get(cid, 0)
                if got != n:
                    r.problem(f'{name}: Statistics says {n} messages on channel {cid}, '
                              f'{got} were read')
            if stats.chunk_count != r.chunks + r.bad_chunks:
                r.problem(f'{name}: Statistics says {stats.chunk_count} chunks, '
                          f'{r.chunks + r.bad_chunks} were found')
        if summary.chunk_indexes:
            missing = [c.chunk_start_offset for c in summary.chunk_indexes
                       if c.chunk_start_offset not in chunk_offsets]
            if missing or len(summary.chunk_indexes) != len(chunk_offsets) + r.bad_chunks:
                r.problem(f'{name}: {len(summary.chunk_indexes)} ChunkIndex records for '
                          f'{len(chunk_offsets)} readable chunks'
                          + (f'; none at byte {missing[0]}' if missing else ''))


class RecordParser:
    """One scan of one MCAP file (see the module docstring); ``parse()`` fills the results.

    Results: ``report`` (a ``ReadReport``), ``catalog`` (schemas, channels, metadata),
    ``segments`` (where the messages are), ``library`` and ``profile`` (from the Header).
    """

    def __init__(self, path: Path) -> None:
        """Prepare to scan ``path`` (nothing is read until :meth:`parse`)."""
        self.path = path
        self.report = ReadReport(path)
        self.catalog = Catalog(path, self.report)
        self.segments: list[Segment] = []
        self.library = ''
        self.profile = ''
        self._last_index: dict[int, list[tuple[int, int]]] | None = None

    def _where(self, offset: int, opcode: int) -> str:
        return where(self.path, offset, opcode)

    def parse(self) -> None:
        """Scan every record once; fill the report, the catalog and the segments."""
        r = self.report
        summary = _Summary()
        chunk_offsets: set[int] = set()
        with open_for_reading(self.path) as fh:
            size = os.fstat(fh.fileno()).st_size
            r.size = size
            magic = fh.read(len(MAGIC))
            if magic != MAGIC:
                raise CorruptRecordingError(
                    f'{self.path}: byte 0: not an MCAP file (starts with {magic[:8]!r}, '
                    f'expected {MAGIC!r})' if magic else
                    f'{self.path}: byte 0: the file is empty, not an MCAP file')
            # a file that ends with the closing magic was finished: nothing in it is "cut"
            fh.seek(max(size - len(MAGIC), len(MAGIC)))
            finished = size >= 2 * len(MAGIC) and fh.read(len(MAGIC)) == MAGIC
            fh.seek(len(MAGIC))
            data_crc = zlib.crc32(magic)
            summary_crc = 0
            pos = len(MAGIC)
            in_summary = False
            summary_start = 0
            first = True
            group: list[int] | None = None  # [offset, count, min time, max time]
            footer_seen = False
            while True:
                head = fh.read(_HEADER.size)
                if len(head) < _HEADER.size:
                    if head:
                        r.lost_bytes = size - pos
                        r.problem(f'{self.path.name}: byte {pos}: file ends inside a record '
                                  'header')
                    elif in_summary:
                        r.problem(f'{self.path.name}: byte {pos}: the summary section ends '
                                  'without a Footer')
                    break
                opcode, length = _HEADER.unpack(head)
                if pos + _HEADER.size + length > size:
                    r.lost_bytes = size - pos
                    text = (f'{self._where(pos, opcode)}: truncated, claims {length} bytes, '
                            f'only {size - pos - _HEADER.size} remain')
                    # a cut index loses nothing (a killed writer); a cut chunk loses messages;
                    # in a finished file the length itself is damaged
                    if opcode in _INDEX_OPCODES and not in_summary and not finished:
                        r.warn(text)
                    else:
                        r.problem(text)
                    break
                body = fh.read(length)
                start = pos
                pos += _HEADER.size + length
                if group is not None and opcode != Opcode.MESSAGE:
                    self.segments.append(Segment(group[2], group[3], group[0], group[1]))
                    group = None
                if opcode not in (Opcode.MESSAGE_INDEX, Opcode.CHUNK):
                    self._last_index = None
                if first and opcode != Opcode.HEADER:
                    r.problem(f'{self._where(start, opcode)}: the first record is not a '
                              'Header')
                if opcode == Opcode.FOOTER:
                    footer_seen = True
                    self._footer(body, head, summary_crc if in_summary else None,
                                 summary_start if in_summary else 0, start, fh)
                    break
                if opcode == Opcode.DATA_END:
                    self._data_end(body, start, data_crc)
                    in_summary = True
                    summary_start = pos
                    continue
                if in_summary:
                    summary_crc = zlib.crc32(body, zlib.crc32(head, summary_crc))
                else:
                    data_crc = zlib.crc32(body, zlib.crc32(head, data_crc))
                try:
                    if opcode == Opcode.MESSAGE and not in_summary:
                        t = self._top_level_message(body, start)
                        if t is not None:
                            if group is None:
                                group = [start, 0, t, t]
                            group[1] += 1
                            group[2], group[3] = min(group[2], t), max(group[3], t)
                    else:
                        self._record(opcode, body, start, first, in_summary, summary,
                                     chunk_offsets)
                except Exception as exc:  # noqa: BLE001 - any parse failure is one problem line
                    r.problem(f'{self._where(start, opcode)} unreadable, skipped: '
                              f'{type(exc).__name__}: {exc}')
                first = False
                if not in_summary:
                    r.readable_bytes = pos
            if group is not None:
                self.segments.append(Segment(group[2], group[3], group[0], group[1]))
            if not footer_seen:
                r.complete = False
        self.catalog.check_summary(summary, chunk_offsets)
        self.catalog.check_type_hashes(self.library)

    def _footer(self, body: bytes, head: bytes, summary_crc: int | None, summary_start: int,
                offset: int, fh: BinaryIO) -> None:
        r = self.report
        try:
            footer = Footer.read(_stream(body))
        except Exception as exc:  # noqa: BLE001 - a short footer is damage, not a crash
            r.problem(f'{self._where(offset, Opcode.FOOTER)} unreadable: '
                      f'{type(exc).__name__}: {exc}')
            return
        tail = fh.read(len(MAGIC) + 1)
        r.complete = tail == MAGIC
        if tail[:len(MAGIC)] != MAGIC:
            r.problem(f'{self.path.name}: byte {offset + _HEADER.size + len(body)}: the closing '
                      'magic after the Footer is missing or wrong')
        elif len(tail) > len(MAGIC):
            r.problem(f'{self.path.name}: byte {offset + _HEADER.size + len(body)}: bytes '
                      'after the closing magic')
        if footer.summary_start and footer.summary_start != summary_start:
            r.problem(f'{self._where(offset, Opcode.FOOTER)}: summary_start '
                      f'{footer.summary_start} but the summary starts at byte {summary_start}')
        if footer.summary_crc and summary_crc is not None:
            crc = zlib.crc32(body[:16], zlib.crc32(head, summary_crc))
            if crc != footer.summary_crc:
                r.problem(f'{self._where(offset, Opcode.FOOTER)}: summary CRC mismatch '
                          f'(computed {crc:#010x}, footer says {footer.summary_crc:#010x})')

    def _data_end(self, body: bytes, offset: int, crc: int) -> None:
        try:
            expected = DataEnd.read(_stream(body)).data_section_crc
        except Exception as exc:  # noqa: BLE001 - a short DataEnd is damage, not a crash
            self.report.problem(f'{self._where(offset, Opcode.DATA_END)} unreadable: '
                                f'{type(exc).__name__}: {exc}')
            return
        if expected and expected != crc:
            self.report.problem(f'{self._where(offset, Opcode.DATA_END)}: data section CRC '
                                f'mismatch (computed {crc:#010x}, file says {expected:#010x}): '
                                'some record before it is damaged')

    def _top_level_message(self, body: bytes, offset: int) -> int | None:
        if len(body) < _MESSAGE_FIXED:
            self.report.problem(f'{self._where(offset, Opcode.MESSAGE)}: {len(body)} bytes, '
                                f'shorter than the {_MESSAGE_FIXED} of its fields')
            return None
        msg = Message.read(_stream(body), len(body))
        self.catalog.count(msg, offset)
        return int(msg.log_time)

    def _record(self, opcode: int, body: bytes, offset: int, first: bool, in_summary: bool,
                summary: _Summary, chunk_offsets: set[int]) -> None:
        r = self.report
        if opcode == Opcode.HEADER:
            header = Header.read(_stream(body))
            if not first:
                r.problem(f'{self._where(offset, opcode)}: a second Header')
            self.profile, self.library = header.profile, header.library
        elif opcode == Opcode.CHUNK:
            if in_summary:
                r.problem(f'{self._where(offset, opcode)}: a Chunk in the summary section')
                return
            self._chunk(body, offset)
            chunk_offsets.add(offset)
        elif opcode == Opcode.SCHEMA:
            schema = Schema.read(_stream(body))
            if in_summary:
                summary.schemas[schema.id] = schema
            else:
                self.catalog.add_schema(schema, offset)
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(_stream(body))
            if in_summary:
                summary.channels[channel.id] = channel
            else:
                self.catalog.add_channel(channel, offset)
        elif opcode == Opcode.METADATA:
            meta = Metadata.read(_stream(body))
            self.catalog.check_metadata_crc(meta, offset, body)
            data = {k: v for k, v in meta.metadata.items() if k != METADATA_CRC_KEY}
            self.catalog.metadata.append((meta.name, data))
            self.catalog.note_metadata(meta)
        elif opcode == Opcode.STATISTICS:
            summary.statistics = Statistics.read(_stream(body))
            r.statistics_messages = summary.statistics.message_count
        elif opcode == Opcode.CHUNK_INDEX:
            summary.chunk_indexes.append(ChunkIndex.read(_stream(body)))
        elif opcode == Opcode.MESSAGE_INDEX and not in_summary:
            self._message_index(body, offset)
        elif opcode in (Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.ATTACHMENT_INDEX,
                        Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET):
            return
        elif opcode == Opcode.MESSAGE:  # in the summary section
            r.problem(f'{self._where(offset, opcode)}: a Message in the summary section')
        else:
            r.problem(f'{self._where(offset, opcode)}: unknown record type '
                      f'({len(body)} bytes) skipped')

    def _message_index(self, body: bytes, offset: int) -> None:
        """Check a MessageIndex against the chunk before it (it is not under any CRC)."""
        expected = self._last_index
        if expected is None:
            return
        channel_id, size = struct.unpack_from('<HI', body)
        if size % 16 or 6 + size != len(body):
            raise CorruptRecordingError(f'records length {size} for a {len(body)}-byte record')
        flat = struct.unpack_from(f'<{size // 8}Q', body, 6)
        got = list(zip(flat[0::2], flat[1::2]))
        if sorted(got) != sorted(expected.get(channel_id, [])):
            self.report.problem(f'{self._where(offset, Opcode.MESSAGE_INDEX)}: channel '
                                f'{channel_id}: {len(got)} entries disagree with the chunk '
                                'before it')

    def _chunk(self, body: bytes, offset: int) -> None:
        r = self.report
        self._last_index = None
        try:
            chunk = Chunk.read(_stream(body))
            records = list(chunk_records(chunk))
        except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad chunk
            r.bad_chunks += 1
            r.problem(f'{self._where(offset, Opcode.CHUNK)} skipped: '
                      f'{type(exc).__name__}: {exc}')
            return
        r.chunks += 1
        lo = hi = -1
        index: dict[int, list[tuple[int, int]]] = {}
        for at, rec in records:
            if isinstance(rec, Message):
                index.setdefault(rec.channel_id, []).append((rec.log_time, at))
                self.catalog.count(rec, offset)
                t = rec.log_time
                lo = t if lo < 0 else min(lo, t)
                hi = max(hi, t)
            elif isinstance(rec, Schema):
                self.catalog.add_schema(rec, offset)
            elif isinstance(rec, Channel):
                self.catalog.add_channel(rec, offset)
        self._last_index = index
        if lo >= 0:
            if lo < chunk.message_start_time or hi > chunk.message_end_time:
                r.problem(f'{self._where(offset, Opcode.CHUNK)}: unordered log: its messages '
                          f'span log times {lo}..{hi} ns, outside the '
                          f'{chunk.message_start_time}..{chunk.message_end_time} it claims')
            self.segments.append(Segment(lo, hi, offset, 0))
