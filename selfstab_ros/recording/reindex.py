"""``selfstab reindex``: make a killed recording whole again, like ``ros2 bag reindex``.

A recording whose writer was killed has no summary, indexes, Statistics or footer (and a bag
folder no ``metadata.yaml``): this package's reader and Foxglove's sequential fallback read it,
``mcap_ros2`` and ``rosbags`` refuse it. ``reindex`` rewrites every unfinished ``.mcap`` of a
file or bag folder from what is readable (schemas, channels, metadata records and every
complete chunk, messages in log-time order), with chunk and message indexes, Statistics, the
summary, the ``rosbag2`` metadata record and the footer; for a folder it then writes
``metadata.yaml`` listing the files. The original of each rewritten file is kept as
``<file>.orig`` unless ``--no-backup``. A damaged input (problems beyond a cut-off end) is
only rewritten with ``--allow-damaged``, and what was dropped is printed
(:mod:`selfstab_ros.recording.damage`, the rule every command that reads a log follows). Pure:
no rclpy.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.bag import LogReport, file_order, resolve_files
from selfstab_ros.recording.bagmeta import (
    METADATA_FILE,
    BagFile,
    BagTopic,
    bag_information,
    dump_information,
    write_metadata_yaml,
)
from selfstab_ros.recording.damage import check_damage
from selfstab_ros.recording.errors import (
    RecordingError,
)
from selfstab_ros.recording.mcapfile import McapFile
from selfstab_ros.recording.qos import parse_offered_qos
from selfstab_ros.recording.reader import Recording
from selfstab_ros.recording.writer import LIBRARY, PROFILE, START_METADATA, _WriteThrough


@dataclass(frozen=True)
class ReindexResult:
    """What reindexing did: files rewritten, files already whole, the metadata file written."""

    rewritten: tuple[Path, ...]
    untouched: tuple[Path, ...]
    metadata_file: Path | None
    messages: int
    problems: tuple[str, ...]


def _bag_topics(rec: Recording) -> list[BagTopic]:
    out = []
    for ch in sorted(rec.channels.values(), key=lambda c: c.id):
        try:
            qos = [p.to_dict() for p in parse_offered_qos(ch.metadata.get('offered_qos_profiles',
                                                                          ''))]
        except ConfigError:
            qos = []
        out.append(BagTopic(ch.topic, ch.type, rec.report.per_topic.get(ch.topic, 0), qos,
                            ch.metadata.get('topic_type_hash', ''), ch.message_encoding))
    return out


def rewrite(rec: Recording, out: Path, *, ros_distro: str = 'jazzy') -> int:
    """Write what ``rec`` holds to ``out`` as a finished MCAP file; return the messages written.

    Raises:
        RecordingError: ``out`` cannot be written.

    """
    start = dict(next((d for n, d in rec.metadata if n == START_METADATA), {}))
    compression = start.get('compression', 'zstd')
    if compression not in ('zstd', 'lz4', 'none'):
        compression = 'zstd'
    try:
        chunk_size = max(1024, int(start.get('chunk_size', 1 << 20)))
    except ValueError:
        chunk_size = 1 << 20
    try:
        sink = _WriteThrough(open(out, 'wb', buffering=0))  # noqa: SIM115
    except OSError as exc:
        raise RecordingError(f'cannot write {out}: {exc}') from None
    try:
        f = McapFile(sink, profile=rec.profile or PROFILE,
                     library=rec.library or f'{LIBRARY} (reindexed)', chunk_size=chunk_size,
                     compression=compression)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for sid, schema in sorted(rec.schemas.items()):
            schema_ids[sid] = f.register_schema(schema.name, schema.encoding, schema.data)
        for cid, ch in sorted(rec.raw_channels.items()):
            channel_ids[cid] = f.register_channel(ch.topic, ch.message_encoding,
                                                  schema_ids.get(ch.schema_id, 0),
                                                  dict(ch.metadata))
        for name, data in rec.metadata:
            if name != 'rosbag2':
                f.add_metadata(name, data)
        n = 0
        for m in rec.messages(log_time_order=True):
            f.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time,
                          m.sequence)
            n += 1
        lo, hi = f.time_range() or (0, 0)
        info = bag_information([BagFile(out.name, lo, hi, n)], _bag_topics(rec),
                               ros_distro=ros_distro)
        f.add_metadata('rosbag2', {'serialized_metadata': dump_information(info),
                                   'ROS_DISTRO': ros_distro})
        f.finish()
    finally:
        sink.close()
    return n


def reindex(source: str | os.PathLike[str], *, backup: bool = True,
            allow_damaged: bool = False) -> ReindexResult:
    """Rewrite the unfinished files of ``source`` (a ``.mcap`` or a bag folder); see module.

    Raises:
        RecordingError: nothing to reindex (no such file, a folder without .mcap files), or a
            file cannot be written.
        CorruptRecordingError: a file is not MCAP.
        DamagedLogError: a file is damaged and not ``allow_damaged``.

    """
    path = Path(source)
    folder = path if path.is_dir() else (path.parent if path.name == METADATA_FILE else None)
    if folder is not None:
        # like ros2 bag reindex: every .mcap of the folder, whatever metadata.yaml said
        files = sorted(folder.glob('*.mcap'), key=file_order)
        if not files:
            raise RecordingError(f'{folder} holds no .mcap files: nothing to reindex')
    else:
        files = resolve_files(path, LogReport(path))
    rewritten, untouched, problems = [], [], []
    messages = 0
    final: list[Recording] = []
    for file in files:
        rec = Recording(file)
        problems += rec.report.problems
        check_damage(file, rec.report.problems, allow_damaged)
        if rec.report.complete and not rec.report.damaged:
            untouched.append(file)
            final.append(rec)
            messages += rec.report.messages
            continue
        tmp = file.with_name(file.name + '.reindex')
        messages += rewrite(rec, tmp)
        if backup:
            os.replace(file, file.with_name(file.name + '.orig'))
        os.replace(tmp, file)
        rewritten.append(file)
        final.append(Recording(file))
    meta = None
    if folder is not None:
        topics: dict[str, BagTopic] = {}
        for rec in final:
            for t in _bag_topics(rec):
                have = topics.get(t.name)
                topics[t.name] = t if have is None else BagTopic(
                    t.name, have.type, have.message_count + t.message_count,
                    have.offered_qos_profiles, have.type_hash, have.serialization_format)
        info = bag_information(
            [BagFile(r.path.name, r.report.first_log_time or 0, r.report.last_log_time or 0,
                     r.report.messages) for r in final], list(topics.values()))
        meta = write_metadata_yaml(folder, info)
    return ReindexResult(tuple(rewritten), tuple(untouched), meta, messages, tuple(problems))
