"""rosbag2 bag metadata (``metadata.yaml`` and the MCAP ``rosbag2`` record), pure.

rosbag2 Jazzy (metadata version 9, ``rosbag2_storage/src/rosbag2_storage/metadata_io.cpp``)
writes ``rosbag2_bagfile_information`` with: ``version``, ``storage_identifier``, ``duration``
``{nanoseconds}``, ``starting_time`` ``{nanoseconds_since_epoch}``, ``message_count``,
``topics_with_message_count`` (``topic_metadata``: ``name``, ``type``, ``serialization_format``,
``offered_qos_profiles``, ``type_description_hash``; and ``message_count``),
``compression_format``, ``compression_mode``, ``relative_file_paths``, ``files`` (``path``,
``starting_time``, ``duration``, ``message_count``), ``custom_data`` and ``ros_distro``.
The same mapping, without the outer key, is the ``serialized_metadata`` of the MCAP
``rosbag2`` metadata record.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from selfstab_ros.core.validation import read_yaml
from selfstab_ros.recording.errors import CorruptRecordingError, RecordingError

VERSION = 9
METADATA_FILE = 'metadata.yaml'
_KEY = 'rosbag2_bagfile_information'
#: the fields rosbag2's reader requires (metadata version 9)
REQUIRED = ('version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
            'topics_with_message_count', 'compression_format', 'compression_mode',
            'relative_file_paths', 'files', 'custom_data', 'ros_distro')


@dataclass(frozen=True)
class BagTopic:
    """A topic as the metadata lists it."""

    name: str
    type: str
    message_count: int
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ''
    serialization_format: str = 'cdr'


@dataclass(frozen=True)
class BagFile:
    """A storage file as the metadata lists it (``path`` relative to the bag folder)."""

    path: str
    start_ns: int
    end_ns: int
    message_count: int


def bag_information(files: Sequence[BagFile], topics: Sequence[BagTopic], *,
                    ros_distro: str = 'jazzy',
                    custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping for these files and topics."""
    used = [f for f in files if f.message_count]
    start = min((f.start_ns for f in used), default=0)
    end = max((f.end_ns for f in used), default=start)
    return {
        'version': VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.type, 'serialization_format': t.serialization_format,
                'offered_qos_profiles': list(t.offered_qos_profiles),
                'type_description_hash': t.type_hash},
             'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{'path': f.path,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns if f.message_count
                                     else 0},
                   'duration': {'nanoseconds': f.end_ns - f.start_ns if f.message_count else 0},
                   'message_count': f.message_count} for f in files],
        'custom_data': dict(custom_data or {}),
        'ros_distro': ros_distro,
    }


def dump_information(info: dict[str, Any]) -> str:
    """Return ``info`` as the YAML of an MCAP ``rosbag2`` record's ``serialized_metadata``."""
    return yaml.safe_dump(info, sort_keys=False, default_flow_style=False)


def write_metadata_yaml(folder: str | os.PathLike[str], info: dict[str, Any]) -> Path:
    """Write ``folder/metadata.yaml`` atomically (a temporary file, then a rename).

    Raises:
        RecordingError: the file cannot be written.

    """
    path = Path(folder) / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    try:
        tmp.write_text(yaml.safe_dump({_KEY: info}, sort_keys=False, default_flow_style=False),
                       encoding='utf-8')
        tmp.replace(path)
    except OSError as exc:
        raise RecordingError(f'cannot write {path}: {exc}') from None
    return path


def read_metadata_yaml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a bag's ``metadata.yaml``; return its ``rosbag2_bagfile_information`` mapping.

    Only what reading needs is required: ``relative_file_paths`` (or ``files``) and a
    ``storage_identifier`` of ``mcap``.

    Raises:
        RecordingError: the file cannot be read, or the bag is not stored as MCAP.
        CorruptRecordingError: the file is not rosbag2 metadata YAML.

    """
    p = Path(path)
    data = read_yaml(p, 'bag metadata', unreadable=RecordingError,
                     invalid=CorruptRecordingError)
    info = data.get(_KEY) if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise CorruptRecordingError(f'{p}: no {_KEY!r} mapping; not rosbag2 metadata')
    storage = info.get('storage_identifier', 'mcap')
    if storage != 'mcap':
        raise RecordingError(f'{p}: storage_identifier {storage!r}: only mcap bags are read '
                             '(convert sqlite3 bags with "ros2 bag convert")')
    files = info.get('relative_file_paths')
    if files is None and isinstance(info.get('files'), list):
        files = [f.get('path') for f in info['files'] if isinstance(f, dict)]
    if not isinstance(files, list) or not all(isinstance(f, str) and f for f in files):
        raise CorruptRecordingError(f'{p}: relative_file_paths is not a list of file names')
    info['relative_file_paths'] = files
    return info


def topic_counts(info: dict[str, Any]) -> dict[str, int]:
    """Messages per topic as the metadata states them (entries it cannot read are left out)."""
    out: dict[str, int] = {}
    for entry in info.get('topics_with_message_count') or []:
        try:
            out[str(entry['topic_metadata']['name'])] = int(entry['message_count'])
        except (KeyError, TypeError, ValueError):
            continue
    return out
