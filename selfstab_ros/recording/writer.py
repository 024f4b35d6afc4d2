"""MCAP writing in rosbag2's layout: pre-serialized CDR messages in, ``ros2``-profile files out.

Pure (no rclpy): the recorder node and the benchmark hand it bytes and nanosecond times.

* profile ``ros2``; one ``ros2msg`` schema per type; channels with message encoding ``cdr`` and
  metadata ``offered_qos_profiles`` (YAML) and ``topic_type_hash`` (RIHS01), as rosbag2 writes;
* log time = receive time, publish time = send time;
* chunked, compressed with zstd or lz4 (or not), memory bounded by the chunk size; a chunk is
  closed at least every ``flush_interval`` seconds of log time so that after a SIGKILL at most
  that much is lost (the complete chunks stay readable, see ``reader.py``);
* files split by size or duration; Statistics, chunk and message indexes in the summary;
* an output path without ``.mcap`` is a rosbag2 bag folder: ``<name>/<name>_0.mcap``,
  ``<name>_1.mcap``, ... and, at close, ``metadata.yaml`` listing them (``bagmeta.py``);
* an optional ``rosbag2`` metadata record (``serialized_metadata``), as ``ros2 bag record``
  writes, and a ``selfstab_recorder`` metadata record at the start naming the flush interval.
"""
from __future__ import annotations

import io
import os
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.bagmeta import (
    BagFile,
    BagTopic,
    bag_information,
    dump_information,
    write_metadata_yaml,
)
from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.mcapfile import McapFile, compressor
from selfstab_ros.recording.qos import parse_offered_qos
from selfstab_ros.recording.schemas import MESSAGE_ENCODING, MessageSchema, message_schema

PROFILE = 'ros2'
LIBRARY = 'selfstab_ros recorder'
START_METADATA = 'selfstab_recorder'
ROSBAG2_METADATA_VERSION = 9
_COMPRESSION = ('zstd', 'lz4', 'none')


@dataclass(frozen=True)
class WriterConfig:
    """How files are written.

    Attributes:
        compression: ``zstd``, ``lz4`` or ``none`` (chunk compression).
        chunk_size: uncompressed bytes per chunk before it is compressed and written.
        flush_interval: seconds (of log time) after which an open chunk is written even if not
            full; bounds what a SIGKILL loses. 0 disables.
        split_size: start a new file after this many bytes; 0 never.
        split_duration: start a new file after this many seconds of log time; 0 never.
        rosbag2_metadata: write the ``rosbag2`` metadata record at close.
        ros_distro: ROS distribution named in the rosbag2 metadata.

    """

    compression: str = 'zstd'
    chunk_size: int = 1024 * 1024
    flush_interval: float = 1.0
    split_size: int = 0
    split_duration: float = 0.0
    rosbag2_metadata: bool = True
    ros_distro: str = 'jazzy'

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            raise ConfigError(
                f'compression must be one of {sorted(_COMPRESSION)}, got {self.compression!r}')
        if self.chunk_size < 1024:
            raise ConfigError(f'chunk_size must be >= 1024 bytes, got {self.chunk_size}')
        for name in ('flush_interval', 'split_size', 'split_duration'):
            if getattr(self, name) < 0:
                raise ConfigError(f'{name} must be >= 0, got {getattr(self, name)}')
        if 0 < self.split_size < 16 * 1024:
            raise ConfigError(f'split_size must be 0 or >= 16384, got {self.split_size}')


@dataclass(frozen=True)
class Topic:
    """A recorded topic: its name, type schema and offered QoS (YAML, rosbag2 format)."""

    name: str
    schema: MessageSchema
    offered_qos_profiles: str = ''
    type_hash: str = ''

    @property
    def type(self) -> str:
        """Full type name ``pkg/msg/Type``."""
        return self.schema.name


@dataclass(frozen=True)
class FileSummary:
    """What one written file holds."""

    path: Path
    messages: int
    per_topic: Mapping[str, int]
    start_ns: int
    end_ns: int
    size: int


@dataclass(frozen=True)
class WriteSummary:
    """What a writer wrote, over all its split files."""

    files: tuple[FileSummary, ...]
    messages: int
    per_topic: Mapping[str, int] = field(default_factory=dict)

    @property
    def paths(self) -> tuple[Path, ...]:
        """The files written, in order."""
        return tuple(f.path for f in self.files)


class _WriteThrough:
    """A file the mcap Writer cannot wrap in a BufferedWriter: each write reaches the kernel."""

    def __init__(self, raw: io.FileIO) -> None:
        self._raw = raw
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = self._raw.write(view)
            if n is None:  # pragma: no cover - only for non-blocking files
                continue
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        self._raw.close()


#: the key of this package's metadata records holding a CRC of the record (name and entries)
METADATA_CRC_KEY = 'selfstab_crc32'


def metadata_crc(name: str, data: Mapping[str, str]) -> str:
    """CRC-32 (8 hex digits) of a metadata record's name and entries, the CRC key left out.

    Top-level metadata records are under no CRC in a file whose writer was killed (no DataEnd);
    this one lets the reader tell a damaged record of ours from an intact one.
    """
    text = name + ''.join(f'\n{k}={v}' for k, v in sorted(data.items())
                          if k != METADATA_CRC_KEY)
    return f'{zlib.crc32(text.encode("utf-8")):08x}'


def with_crc(name: str, data: Mapping[str, str]) -> dict[str, str]:
    """``data`` with its ``selfstab_crc32`` entry (see ``metadata_crc``)."""
    out = {k: v for k, v in data.items() if k != METADATA_CRC_KEY}
    out[METADATA_CRC_KEY] = metadata_crc(name, out)
    return out


def split_path(path: Path, index: int) -> Path:
    """Return the name of split file ``index`` (0 is ``path`` itself)."""
    return path if index == 0 else path.with_name(f'{path.stem}_{index}{path.suffix}')


def is_bag_folder_path(path: str | os.PathLike[str]) -> bool:
    """Whether a recorder output names a bag folder (no ``.mcap`` suffix) rather than a file."""
    return Path(path).suffix != '.mcap'


def bag_file_path(folder: Path, index: int) -> Path:
    """Return the name of file ``index`` in a bag folder, as rosbag2 names them."""
    return folder / f'{folder.name}_{index}.mcap'


class McapWriter:
    """Write pre-serialized ROS 2 messages to MCAP files rosbag2 and Foxglove read.

    Use ``add_topic`` once per topic (returns the id to pass to ``write``), ``write`` per
    message, and ``close`` (also on SIGINT/SIGTERM) to write the summary and footer.
    """

    def __init__(self, path: str | os.PathLike[str], config: WriterConfig | None = None,
                 *, description: Mapping[str, str] | None = None) -> None:
        """Open ``path`` for writing (a missing parent directory is created).

        Raises:
            RecordingError: the file cannot be created.

        """
        self.config = config or WriterConfig()
        self.base_path = Path(path)
        self._description = dict(description or {})
        self._topics: list[Topic] = []
        self._schema_ids: dict[str, int] = {}
        self._files: list[FileSummary] = []
        self._file_index = 0
        self._closed = False
        self._flush_ns = int(self.config.flush_interval * 1e9)
        self._split_ns = int(self.config.split_duration * 1e9)
        self._split_size = int(self.config.split_size)
        self.bag_folder = is_bag_folder_path(self.base_path)
        # The compression library's import is the slow part of opening a file: done before the
        # file exists, a Ctrl-C during it leaves no file rather than one without a header.
        compressor(self.config.compression)
        try:
            self._open_file(self._file_path(0))
        except RecordingError:
            raise  # not created: nothing to finish
        except BaseException:
            if hasattr(self, '_writer'):  # interrupted (a Ctrl-C) with the file open
                self.close()  # finish it: an empty recording, not one without its footer
            raise

    def _file_path(self, index: int) -> Path:
        if self.bag_folder:
            return bag_file_path(self.base_path, index)
        return split_path(self.base_path, index)

    # --- files -------------------------------------------------------------------------------

    def _open_file(self, path: Path) -> None:
        # the state of a new file first: from the McapFile on, close() can finish it
        self._schema_ids = {}
        self._file_start = -1
        self._next_flush = -1
        self._split_at = -1
        self._since_size_check = 0
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            # Unbuffered: every chunk goes to the kernel as soon as it is complete, so a
            # SIGKILL cannot lose a chunk the writer has finished.
            self._fh = _WriteThrough(open(path, 'wb', buffering=0))  # noqa: SIM115
        except OSError as exc:
            raise RecordingError(f'cannot create recording {path}: {exc}') from None
        self._path = path
        self._writer = McapFile(self._fh, profile=PROFILE, library=LIBRARY,
                                chunk_size=self.config.chunk_size,
                                compression=self.config.compression)
        self._add_message = self._writer.add_message
        start = {'flush_interval': repr(self.config.flush_interval),
                 'chunk_size': str(self.config.chunk_size),
                 'compression': self.config.compression, 'file_index': str(self._file_index)}
        start.update(self._description)
        self._writer.add_metadata(START_METADATA, with_crc(START_METADATA, start))
        for topic in self._topics:
            self._register(topic)

    def _register(self, topic: Topic) -> int:
        schema_id = self._schema_ids.get(topic.schema.name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                topic.schema.name, topic.schema.encoding, topic.schema.text.encode('utf-8'))
            self._schema_ids[topic.schema.name] = schema_id
        return self._writer.register_channel(
            topic.name, MESSAGE_ENCODING, schema_id,
            {'offered_qos_profiles': topic.offered_qos_profiles,
             'topic_type_hash': topic.type_hash or topic.schema.type_hash})

    def _file_counts(self) -> list[int]:
        counts = self._writer.message_counts()
        return [counts.get(i + 1, 0) for i in range(len(self._topics))]

    def _finish_file(self) -> None:
        if self.config.rosbag2_metadata:
            self._writer.add_metadata('rosbag2', {
                'serialized_metadata': self._rosbag2_metadata(),
                'ROS_DISTRO': self.config.ros_distro})
        counts = self._file_counts()
        start, end = self._writer.time_range() or (0, 0)
        self._writer.finish()
        size = self._fh.tell()
        self._fh.close()
        self._files.append(FileSummary(
            self._path, sum(counts), {t.name: c for t, c in zip(self._topics, counts)},
            start, end, size))

    def _bag_topics(self, counts: Sequence[int]) -> list[BagTopic]:
        return [BagTopic(t.name, t.type, c,
                         [p.to_dict() for p in parse_offered_qos(t.offered_qos_profiles)],
                         t.type_hash or t.schema.type_hash, MESSAGE_ENCODING)
                for t, c in zip(self._topics, counts)]

    def _rosbag2_metadata(self) -> str:
        start, end = self._writer.time_range() or (0, 0)
        counts = self._file_counts()
        info = bag_information([BagFile(self._path.name, start, end, sum(counts))],
                               self._bag_topics(counts), ros_distro=self.config.ros_distro)
        return dump_information(info)

    def _write_bag_metadata(self) -> None:
        totals = self.counts()
        info = bag_information(
            [BagFile(f.path.name, f.start_ns, f.end_ns, f.messages) for f in self._files],
            self._bag_topics([totals.get(t.name, 0) for t in self._topics]),
            ros_distro=self.config.ros_distro)
        write_metadata_yaml(self.base_path, info)

    def _roll(self, log_time: int) -> None:
        self._finish_file()
        self._file_index += 1
        self._open_file(self._file_path(self._file_index))

    # --- public ------------------------------------------------------------------------------

    @property
    def topics(self) -> tuple[Topic, ...]:
        """The topics added so far, in id order."""
        return tuple(self._topics)

    @property
    def path(self) -> Path:
        """The file being written now."""
        return self._path

    @property
    def paths(self) -> tuple[Path, ...]:
        """Every file written so far, the open one last."""
        done = tuple(f.path for f in self._files)
        return done if self._closed else (*done, self._path)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (string keys and values) to the current file."""
        if self._closed:
            raise RecordingError('writer is closed')
        self._writer.add_metadata(name, with_crc(name, data) if name.startswith('selfstab')
                                  else dict(data))

    def add_topic(self, name: str, type_name: str | MessageSchema, *,
                  offered_qos_profiles: str = '', type_hash: str = '') -> int:
        """Add a topic; return its id for ``write``.

        Raises:
            SchemaNotFoundError: no installed definition for the type.
            RecordingError: the topic was added already, or the writer is closed.

        """
        if self._closed:
            raise RecordingError('writer is closed')
        if any(t.name == name for t in self._topics):
            raise RecordingError(f'topic {name!r} added twice')
        schema = type_name if isinstance(type_name, MessageSchema) else message_schema(type_name)
        topic = Topic(name, schema, offered_qos_profiles, type_hash)
        self._topics.append(topic)
        channel_id = self._register(topic)
        return channel_id

    def write(self, topic_id: int, data: bytes, log_time: int, publish_time: int,
              sequence: int = 0) -> None:
        """Write one message: CDR bytes, receive time and send time in ns since the epoch."""
        # The hot path: one comparison and the packing; the rest runs at boundaries
        # (first message, flush interval, split) or every 64 KiB when splitting by size.
        if log_time >= self._next_flush:
            self._on_boundary(log_time)
        self._add_message(topic_id, log_time, data, publish_time, sequence)
        if self._split_size:
            self._since_size_check += len(data) + 40
            if self._since_size_check > 65536:
                self._since_size_check = 0
                if self._fh.tell() >= self._split_size:
                    self._roll(log_time)

    def _on_boundary(self, log_time: int) -> None:
        # Runs at the first message of a file and then once per flush interval, so the
        # per-message path stays one comparison.
        if self._file_start < 0:
            self._file_start = log_time
            self._split_at = log_time + self._split_ns if self._split_ns else -1
        elif self._split_at >= 0 and log_time >= self._split_at:
            self._roll(log_time)
            self._file_start = log_time
            self._split_at = log_time + self._split_ns
        elif self._flush_ns:
            self._writer.flush()
        self._next_flush = log_time + self._flush_ns if self._flush_ns else (
            self._split_at if self._split_at >= 0 else 1 << 63)
        if self._split_at >= 0:
            self._next_flush = min(self._next_flush, self._split_at)

    def flush(self) -> None:
        """Write the open chunk now (it stays readable after a crash)."""
        if not self._closed:
            self._writer.flush()

    def maybe_flush(self, now_ns: int) -> bool:
        """Write the open chunk if a flush interval passed with no message (call on a timer).

        Returns whether a chunk was written.
        """
        if self._closed or not self._flush_ns or self._file_start < 0:
            return False
        if now_ns >= self._next_flush:
            self._writer.flush()
            self._next_flush = now_ns + self._flush_ns
            return True
        return False

    def counts(self) -> dict[str, int]:
        """Messages written per topic, over all files so far."""
        done = {t.name: 0 for t in self._topics}
        for f in self._files:
            for k, v in f.per_topic.items():
                done[k] = done.get(k, 0) + v
        if not self._closed:
            for t, c in zip(self._topics, self._file_counts()):
                done[t.name] += c
        return done

    def close(self) -> WriteSummary:
        """Finish the file (summary, statistics, footer); idempotent; return what was written."""
        if not self._closed:
            self._closed = True
            self._finish_file()
            if self.bag_folder:
                self._write_bag_metadata()
        counts = self.counts()
        return WriteSummary(tuple(self._files), sum(counts.values()), counts)

    def __enter__(self) -> McapWriter:
        """Return the writer itself."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the writer."""
        self.close()
