"""One entry point for every log: a single ``.mcap``, a split set, or a rosbag2 bag folder.

``open_log(source)`` takes

* a ``.mcap`` file: with its split siblings ``<stem>_1.mcap``, ``<stem>_2.mcap``, ... when this
  package's recorder wrote them as one recording (their ``selfstab_recorder`` metadata says so);
* a folder with ``metadata.yaml`` (rosbag2's layout, as ``ros2 bag record``, ``rosbags`` and
  this package's recorder write it), or that ``metadata.yaml`` itself; a folder of ``.mcap``
  files without one is read in name order, with a warning (``selfstab reindex`` writes it);
* a list of ``.mcap`` files (one recording, in that order).

``Log.messages()`` yields the messages in log-time order across every channel and file (ties in
file order), and ``Log.report`` says what was read and every problem: ``report.damaged`` is the
flag the what-if and learning-from-logs check, ``report.problems`` the one-line reasons (file,
byte offset, record). The interface mirrors ``Recording`` (``path``, ``channels``, ``topics``,
``select``, ``messages``, ``decoder``, ``sequence_summary``). Pure: no rclpy.
"""
from __future__ import annotations

import heapq
import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from selfstab_ros.recording.bagmeta import METADATA_FILE, read_metadata_yaml, topic_counts
from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.reader import (
    RecordedMessage,
    Recording,
    TopicSelection,
    make_decoder,
    sequence_summary,
)
from selfstab_ros.recording.records import ChannelInfo, ReadReport
from selfstab_ros.recording.writer import START_METADATA, split_path

_INDEX = re.compile(r'_(\d+)$')


@dataclass
class LogReport:
    """What was read from every file of a log, and every problem (damage) met.

    ``problems`` holds every file's problems and the log's own (a listed file missing, counts
    that disagree with ``metadata.yaml``); ``warnings`` every note, problems included (live
    lists, as in ``ReadReport``); ``damaged`` is true when there is any problem.
    """

    path: Path
    files: list[ReadReport] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    metadata_file: Path | None = None

    def warn(self, text: str) -> None:
        """Add a warning once."""
        if text not in self.warnings:
            self.warnings.append(text)

    def problem(self, text: str) -> None:
        """Add a problem (damage) once; it is a warning too."""
        if text not in self.problems:
            self.problems.append(text)
        self.warn(text)

    def add_file(self, report: ReadReport) -> None:
        """Take in one file's report: its problems and warnings become the log's."""
        self.files.append(report)
        for w in report.warnings:
            if w in report.problems:
                self.problem(w)
            else:
                self.warn(w)
        if report.more_problems:
            self.problem(f'{report.path.name}: {report.more_problems} more problems not listed')

    @property
    def damaged(self) -> bool:
        """Whether any problem was found (what is read may be incomplete or wrong)."""
        return bool(self.problems)

    @property
    def complete(self) -> bool:
        """Whether every file was finished by its writer (summary and footer present)."""
        return bool(self.files) and all(f.complete for f in self.files)

    @property
    def status(self) -> str:
        """``DAMAGED``, ``complete`` or ``INCOMPLETE``."""
        if self.damaged:
            return 'DAMAGED'
        return 'complete' if self.complete else 'INCOMPLETE'

    @property
    def messages(self) -> int:
        """Messages read, over all files."""
        return sum(f.messages for f in self.files)

    @property
    def per_topic(self) -> dict[str, int]:
        """Messages read per topic, over all files."""
        out: dict[str, int] = {}
        for f in self.files:
            for topic, n in f.per_topic.items():
                out[topic] = out.get(topic, 0) + n
        return out

    @property
    def first_log_time(self) -> int | None:
        """Earliest log time read (ns)."""
        times = [f.first_log_time for f in self.files if f.first_log_time is not None]
        return min(times) if times else None

    @property
    def last_log_time(self) -> int | None:
        """Latest log time read (ns)."""
        times = [f.last_log_time for f in self.files if f.last_log_time is not None]
        return max(times) if times else None

    def describe(self) -> str:
        """Return a human-readable account: the log as a whole, then each file."""
        lines = [f'{self.path}: {len(self.files)} file(s), {self.messages} messages, '
                 f'{self.status}']
        if self.metadata_file is not None:
            lines.append(f'  bag metadata: {self.metadata_file}')
        first, last = self.first_log_time, self.last_log_time
        if first is not None and last is not None:
            lines.append(f'  log time {first} .. {last} ns ({(last - first) / 1e9:.3f} s)')
        file_notes = {w for f in self.files for w in f.warnings}
        lines += [f'  DAMAGE: {p}' for p in self.problems if p not in file_notes]
        lines += [f'  warning: {w}' for w in self.warnings
                  if w not in file_notes and w not in self.problems]
        for f in self.files:
            lines += ['  ' + line for line in f.describe().splitlines()]
        return '\n'.join(lines)


def _file_index(rec: Recording) -> int | None:
    for name, data in rec.metadata:
        if name == START_METADATA:
            try:
                return int(data.get('file_index', ''))
            except ValueError:
                return None
    return None


def file_order(path: Path) -> tuple[str, int, str]:
    """Sort key of bag files: ``run_2.mcap`` before ``run_10.mcap``."""
    m = _INDEX.search(path.stem)
    return (path.stem[:m.start()] if m else path.stem, int(m.group(1)) if m else -1, path.name)


def resolve_files(source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
                  report: LogReport) -> list[Path]:
    """Return the ``.mcap`` files of ``source`` (see ``open_log``), noting problems in ``report``.

    Raises:
        RecordingError: nothing to read at ``source``.

    """
    if not isinstance(source, (str, os.PathLike)):
        files = [Path(p) for p in source]
        if not files:
            raise RecordingError('no recording files given')
        return files
    path = Path(source)
    if path.name == METADATA_FILE and path.is_file():
        path = path.parent
    if path.is_dir():
        meta = path / METADATA_FILE
        if meta.is_file():
            info = read_metadata_yaml(meta)
            report.metadata_file = meta
            files = []
            for name in info['relative_file_paths']:
                f = path / name
                if f.is_file():
                    files.append(f)
                else:
                    report.problem(f'{meta}: lists {name}, which does not exist')
            if not files:
                raise RecordingError(f'{meta}: none of the listed files exist: '
                                     f'{", ".join(info["relative_file_paths"])}')
            return files
        found = sorted(path.glob('*.mcap'), key=file_order)
        if not found:
            raise RecordingError(f'{path} is a folder with neither {METADATA_FILE} nor .mcap '
                                 'files: not a bag')
        report.warn(f'{path} has no {METADATA_FILE}; reading its {len(found)} .mcap file(s) '
                    'in name order ("selfstab reindex" writes the metadata)')
        return found
    if not path.exists():
        raise RecordingError(f'recording {path} does not exist')
    return [path]


@dataclass(frozen=True)
class _Source:
    """One file of a log and how its channel ids map to the log's."""

    recording: Recording
    channel_map: dict[int, int]


class Log(TopicSelection):
    """A recording made of one or more MCAP files, read as one (see the module docstring)."""

    def __init__(self, source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
                 *, splits: bool = True) -> None:
        """Open every file of ``source`` and scan it (``splits``: find split siblings).

        Raises:
            RecordingError: nothing to read, or a file cannot be read.
            CorruptRecordingError: a file is not MCAP, or ``metadata.yaml`` is not rosbag2's.

        """
        label = (Path(source) if isinstance(source, (str, os.PathLike))
                 else Path(next(iter(source), '.')))
        self.path = label
        self.report = LogReport(label)
        files = resolve_files(source, self.report)
        recordings = [Recording(f) for f in files]
        if (splits and len(recordings) == 1 and isinstance(source, (str, os.PathLike))
                and Path(source).is_file() and _file_index(recordings[0]) == 0):
            k = 1
            while split_path(files[0], k).is_file():
                nxt = Recording(split_path(files[0], k))
                if _file_index(nxt) != k:
                    break
                recordings.append(nxt)
                k += 1
        self.recordings: tuple[Recording, ...] = tuple(recordings)
        self.paths: tuple[Path, ...] = tuple(r.path for r in recordings)
        for r in recordings:
            self.report.add_file(r.report)
        self.channels: dict[int, ChannelInfo] = {}
        self._sources: list[_Source] = []
        by_topic: dict[str, ChannelInfo] = {}
        for rec in recordings:
            mapping: dict[int, int] = {}
            for cid, ch in sorted(rec.channels.items()):
                have = by_topic.get(ch.topic)
                if have is None:
                    have = replace(ch, id=len(by_topic) + 1)
                    by_topic[ch.topic] = have
                    self.channels[have.id] = have
                elif have.type != ch.type:
                    self.report.problem(f'{rec.path.name}: topic {ch.topic!r} has type '
                                        f'{ch.type!r}, {have.type!r} in an earlier file; '
                                        'its messages here are skipped')
                    continue
                mapping[cid] = have.id
            self._sources.append(_Source(rec, mapping))
        if self.report.metadata_file is not None:
            self._check_metadata(self.report.metadata_file)

    def _check_metadata(self, meta: Path) -> None:
        info = read_metadata_yaml(meta)
        if len(self.recordings) < len(info['relative_file_paths']):
            return  # a missing file is already a problem; the counts cannot agree
        try:
            stated = int(info.get('message_count', -1))
        except (TypeError, ValueError):
            stated = -1
        if stated >= 0 and stated != self.report.messages:
            self.report.problem(f'{meta}: says {stated} messages, {self.report.messages} were '
                                'read')
        got = self.report.per_topic
        for topic, n in topic_counts(info).items():
            if got.get(topic, 0) != n:
                self.report.problem(f'{meta}: says {n} messages on {topic}, '
                                    f'{got.get(topic, 0)} were read')

    # --- the Recording-like interface --------------------------------------------------------

    def messages(self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[RecordedMessage]:
        """Yield messages in log-time order across channels and files (ties in file order).

        ``topics`` None: all. ``start_ns`` / ``end_ns``: only log times in that closed range.
        ``channel_id`` is the log's id (``self.channels``), the same in every file.
        """
        ids = self.select(topics)
        segments = []
        for k, src in enumerate(self._sources):
            for seg in src.recording.segments:
                if end_ns is not None and seg.start > end_ns:
                    continue
                if start_ns is not None and seg.end < start_ns:
                    continue
                segments.append((seg.start, k, seg.offset, seg))
        segments.sort(key=lambda s: s[:3])
        heap: list[tuple[int, int, int, RecordedMessage]] = []
        n = 0
        with ExitStack() as stack:
            handles = [stack.enter_context(src.recording.open_file()) for src in self._sources]
            for seg_start, k, _, seg in segments:
                while heap and heap[0][0] < seg_start:
                    yield heapq.heappop(heap)[3]
                src = self._sources[k]
                for m in src.recording.read_segment(handles[k], seg):
                    cid = src.channel_map.get(m.channel_id)
                    if cid is None or (ids is not None and cid not in ids):
                        continue
                    t = m.log_time
                    if (start_ns is not None and t < start_ns) or (
                            end_ns is not None and t > end_ns):
                        continue
                    heapq.heappush(heap, (t, k, n, RecordedMessage(
                        self.channels[cid].topic, t, m.publish_time, m.data, cid, m.sequence)))
                    n += 1
            while heap:
                yield heapq.heappop(heap)[3]

    def sequence_summary(self) -> dict[str, tuple[int, int, int]]:
        """``(first seq, last seq, messages)`` per topic carrying our JSON ``seq``."""
        ids = {c.id for c in self.channels.values() if c.type == 'std_msgs/msg/String'}
        json_channels = {c: self.channels[c] for c in ids}
        return sequence_summary(json_channels, self.messages(
            [self.channels[c].topic for c in ids]) if ids else [])

    def decoder(self, topic: str) -> Callable[[bytes], Any] | None:
        """Return a function decoding one message of ``topic`` (None, with a warning, if not)."""
        return make_decoder(self.topics.get(topic), topic, self.path.name, self.report)


def open_log(source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], *,
             splits: bool = True) -> Log:
    """Open a ``.mcap`` (with its split siblings), a bag folder, or a list of files as one log.

    Raises:
        RecordingError: nothing to read at ``source``, or a file cannot be read.
        CorruptRecordingError: a file is not MCAP, or ``metadata.yaml`` is not rosbag2's.

    """
    return Log(source, splits=splits)
