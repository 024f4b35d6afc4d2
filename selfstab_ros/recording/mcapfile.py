"""The MCAP file format, written with a lean per-message path (MCAP spec v0, mcap.dev/spec).

``McapFile`` has the subset of ``mcap.writer.Writer``'s interface the recorder needs. Messages
are packed straight into the open chunk's buffer with one ``struct`` call and their message
index kept as flat lists, which makes the per-message path several times cheaper than the
``mcap`` package's (the benchmark measures it); every other record is built by
``mcap.records``, so the layout is the reference library's. Differences from ``mcap.Writer``,
all valid MCAP: schemas, channels and metadata are written at top level as soon as they are
registered (so a file cut short still has them before its chunks), schemas and channels again
in the next chunk (as ``mcap.Writer`` puts them, under the chunk's CRC), and no attachments. The
DataEnd record carries the CRC of the data section, so any damaged byte of a finished file is
detected (``reader.py`` checks it).
"""
from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from typing import Any, Protocol

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b'\x89MCAP0\r\n'
_MESSAGE = struct.Struct('<BQHIQQ')  # opcode, record length, channel, sequence, log, publish
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_RECORD = struct.Struct('<BQ')


class Sink(Protocol):
    """Where the bytes go: ``write`` and ``tell``."""

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Write all of ``data``."""

    def tell(self) -> int:
        """Bytes written so far."""


def compressor(name: str) -> Callable[[bytes], bytes]:
    """The chunk compression ``name`` (zstd, lz4 or none) as a function of the chunk's bytes.

    Imports the compression library at its first use (some tens of milliseconds for zstd).
    """
    if name == 'zstd':
        import zstandard
        compressor = zstandard.ZstdCompressor()  # level 3, as the mcap package uses
        return compressor.compress
    if name == 'lz4':
        import lz4.frame
        return lz4.frame.compress
    return bytes


class McapFile:
    """Write one MCAP file: header, top-level schemas/channels/metadata, chunks, summary."""

    def __init__(self, sink: Sink, *, profile: str, library: str, chunk_size: int,
                 compression: str) -> None:
        """Write the magic and the header; messages go into chunks of ``chunk_size`` bytes."""
        self._sink = sink
        self._chunk_size = chunk_size
        self._compression = '' if compression == 'none' else compression
        self._compress = compressor(compression)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._buf = bytearray()
        self._index: dict[int, list[int]] = {}
        self.message_start = -1
        self.message_end = 0
        self._finished = False
        self._data_crc = 0  # CRC-32 of the data section, written in DataEnd
        self._write(MAGIC)
        self._record(Header(profile=profile, library=library))

    def _write(self, data: bytes | bytearray | memoryview) -> None:
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._sink.write(data)

    def _record(self, rec: McapRecord) -> tuple[int, int]:
        builder = RecordBuilder()
        rec.write(builder)
        data = builder.end()  # type: ignore[no-untyped-call]
        offset = self._sink.tell()
        self._write(data)
        return offset, len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema; return its id (1, 2, ...)."""
        sid = len(self.schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self.schemas[sid] = schema
        self._record(schema)
        self._copy_into_chunk(schema)
        return sid

    def _copy_into_chunk(self, rec: McapRecord) -> None:
        # A second copy in the next chunk, under its CRC: a damaged top-level copy in a file
        # without DataEnd (a killed writer) then differs from it, and the reader says so.
        builder = RecordBuilder()
        rec.write(builder)
        self._buf += builder.end()  # type: ignore[no-untyped-call]

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        """Add a channel; return its id (1, 2, ...)."""
        cid = len(self.channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata))
        self.channels[cid] = channel
        self.counts[cid] = 0
        self._index[cid] = []
        self._record(channel)
        self._copy_into_chunk(channel)
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Add a metadata record (indexed in the summary)."""
        offset, length = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """Add one message to the open chunk; the chunk is written when it is full."""
        buf = self._buf
        index = self._index[channel_id]
        index.append(log_time)
        index.append(len(buf))
        buf += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                             log_time, publish_time)
        buf += data
        if len(buf) > self._chunk_size:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk (if it holds messages) and its message indexes."""
        buf = self._buf
        if not any(self._index.values()):
            return  # no message yet: schema and channel copies wait for the next chunk
        times: list[int] = []
        for cid, index in self._index.items():
            if index:
                times.append(min(index[0::2]))
                times.append(max(index[0::2]))
                self.counts[cid] += len(index) // 2
        start, end = min(times), max(times)
        raw = bytes(buf)
        compressed = self._compress(raw)
        chunk = Chunk(compression=self._compression, data=compressed, message_start_time=start,
                      message_end_time=end, uncompressed_crc=zlib.crc32(raw),
                      uncompressed_size=len(raw))
        chunk_offset, chunk_length = self._record(chunk)
        index_start = self._sink.tell()
        offsets: dict[int, int] = {}
        parts = []
        pos = index_start
        for cid, index in self._index.items():
            if not index:
                continue
            n = len(index)
            record = struct.pack(f'<BQHI{n}Q', Opcode.MESSAGE_INDEX, 2 + 4 + 8 * n, cid, 8 * n,
                                 *index)
            offsets[cid] = pos
            pos += len(record)
            parts.append(record)
            index.clear()
        self._write(b''.join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=pos - index_start, compression=self._compression,
            compressed_size=len(compressed), uncompressed_size=len(raw)))
        if self.message_start < 0 or start < self.message_start:
            self.message_start = start
        self.message_end = max(self.message_end, end)
        self._buf = bytearray()

    def tell(self) -> int:
        """Bytes in the file so far (the open chunk not included)."""
        return self._sink.tell()

    def message_counts(self) -> dict[int, int]:
        """Messages added per channel id, the open chunk included."""
        return {c: n + len(self._index[c]) // 2 for c, n in self.counts.items()}

    def time_range(self) -> tuple[int, int] | None:
        """(first, last) log time added so far, the open chunk included; None if no message."""
        lo, hi = self.message_start, self.message_end
        for index in self._index.values():
            if index:
                times = index[0::2]
                lo = min(times) if lo < 0 else min(lo, min(times))
                hi = max(hi, max(times))
        return None if lo < 0 else (lo, hi)

    def finish(self) -> None:
        """Write the open chunk, DataEnd, the summary (with Statistics), offsets and footer."""
        if self._finished:
            return
        self._finished = True
        self.flush()
        end = RecordBuilder()
        DataEnd(data_section_crc=self._data_crc).write(end)
        self._sink.write(end.end())  # type: ignore[no-untyped-call]
        summary_start = self._sink.tell()
        builder = RecordBuilder()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: list[Any]) -> None:
            if not records:
                return
            begin = builder.count
            for rec in records:
                rec.write(builder)
            groups.append((opcode, summary_start + begin, builder.count - begin))

        group(Opcode.SCHEMA, list(self.schemas.values()))
        group(Opcode.CHANNEL, list(self.channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(self.counts.values()), schema_count=len(self.schemas),
            channel_count=len(self.channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=max(self.message_start, 0), message_end_time=self.message_end,
            channel_message_counts={c: n for c, n in self.counts.items() if n})])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        summary_offset_start = summary_start + builder.count
        for opcode, begin, length in groups:
            SummaryOffset(group_opcode=opcode, group_start=begin,
                          group_length=length).write(builder)
        body = builder.end()  # type: ignore[no-untyped-call]
        # the footer's CRC covers the summary through the footer's summary_offset_start field
        head = _RECORD.pack(Opcode.FOOTER, 8 + 8 + 4) + struct.pack(
            '<QQ', summary_start, summary_offset_start)
        crc = zlib.crc32(head, zlib.crc32(body))
        self._sink.write(body)
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(footer)
        self._sink.write(footer.end())  # type: ignore[no-untyped-call]
        self._sink.write(MAGIC)
