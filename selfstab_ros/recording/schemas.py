"""ROS 2 message schemas for MCAP, written exactly as rosbag2's MCAP storage plugin writes them.

A schema is named like ``geometry_msgs/msg/Twist`` with encoding ``ros2msg``; its text is the
root ``.msg`` file followed, for each dependency (sorted, depth first, each once), by a newline,
a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text (rosbag2_cpp
``LocalMessageDefinitionSource::get_full_text``). The ``.msg`` files and the RIHS01 type hashes
(``.json`` type descriptions) are read from ``share/<pkg>/msg/`` of the ROS install: the
``AMENT_PREFIX_PATH`` entries and the running interpreter's prefix (the PyPI wheels install there).
"""
from __future__ import annotations

import functools
import json
import os
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from selfstab_ros.recording.errors import SchemaNotFoundError

SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
SEPARATOR = '=' * 80

# The same field-type pattern rosbag2 uses, so dependencies come out identical.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
_IDENT = r'[A-Za-z][A-Za-z0-9_]*'
_NAME = re.compile(rf'^({_IDENT})/(?:({_IDENT})/)?({_IDENT})$')


@dataclass(frozen=True)
class MessageSchema:
    """A message type's MCAP schema.

    Attributes:
        name: the full type name, ``pkg/msg/Type``.
        text: the ros2msg schema text (root definition and its dependencies).
        type_hash: the RIHS01 type hash, or ``''`` when the install has no type description.

    """

    name: str
    text: str
    type_hash: str

    @property
    def encoding(self) -> str:
        """Schema encoding, always ``ros2msg``."""
        return SCHEMA_ENCODING


def normalize_type_name(name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type``, ``pkg/Type`` or ``pkg.msg.Type``.

    Raises:
        SchemaNotFoundError: the name is not a ROS message type name.

    """
    m = _NAME.match(name.strip().replace('.', '/'))
    if not m:
        raise SchemaNotFoundError(f'{name!r} is not a ROS message type name (pkg/msg/Type)')
    pkg, ns, typ = m.groups()
    return f'{pkg}/{ns or "msg"}/{typ}'


def share_directories() -> list[Path]:
    """Return the ``share`` directories searched for interface files, in search order."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share.is_dir() and share not in seen:
            seen.append(share)
    return seen


def _interface_file(pkg: str, ns: str, typ: str, suffix: str) -> Path | None:
    for share in share_directories():
        candidate = share / pkg / ns / f'{typ}{suffix}'
        if candidate.is_file():
            return candidate
    return None


@functools.cache
def message_definition(name: str) -> str:
    """Return the ``.msg`` text of one type (``pkg/msg/Type``), exactly as installed.

    Raises:
        SchemaNotFoundError: no ``.msg`` file for the type in any searched share directory.

    """
    pkg, ns, typ = normalize_type_name(name).split('/')
    path = _interface_file(pkg, ns, typ, '.msg')
    if path is None:
        dirs = ', '.join(str(d) for d in share_directories()) or 'none'
        raise SchemaNotFoundError(
            f'no definition {pkg}/{ns}/{typ}.msg for {name!r} (searched share directories: '
            f'{dirs}); install the package or set AMENT_PREFIX_PATH')
    return path.read_text(encoding='utf-8')


def dependencies(text: str, package: str) -> list[str]:
    """Return the sorted ``pkg/Type`` names a ``.msg`` text refers to (rosbag2's rule)."""
    found = set()
    for m in _FIELD_TYPE.finditer(text):
        typ = m.group(1)
        if typ in _PRIMITIVES:
            continue
        found.add(typ if '/' in typ else f'{package}/{typ}')
    return sorted(found)


def _short(name: str) -> str:
    pkg, ns, typ = normalize_type_name(name).split('/')
    return f'{pkg}/{typ}' if ns == 'msg' else f'{pkg}/{ns}/{typ}'


@functools.cache
def schema_text(name: str) -> str:
    """Return the full ros2msg schema text of a type, as rosbag2 writes it."""
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaNotFoundError(f'definition of {name!r} nests too deeply')
        text = message_definition(type_name)
        package = normalize_type_name(type_name).split('/')[0]
        out = [text]
        for dep in dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                out.append(f'\n{SEPARATOR}\nMSG: {dep}\n')
                out.append(append(dep, depth - 1))
        return ''.join(out)

    return append(normalize_type_name(name), 50)


@functools.cache
def type_hash(name: str) -> str:
    """Return the RIHS01 hash of a type from its installed ``.json`` description, or ``''``."""
    full = normalize_type_name(name)
    pkg, ns, typ = full.split('/')
    path = _interface_file(pkg, ns, typ, '.json')
    if path is None:
        return ''
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        for entry in data.get('type_hashes', ()):
            if entry.get('type_name') == full:
                return str(entry['hash_string'])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ''
    return ''


def message_schema(name: str) -> MessageSchema:
    """Return the complete MCAP schema of a message type.

    Raises:
        SchemaNotFoundError: the type, or one of its dependencies, has no installed definition.

    """
    full = normalize_type_name(name)
    return MessageSchema(full, schema_text(full), type_hash(full))


def schemas_for(names: Iterable[str]) -> dict[str, MessageSchema]:
    """Return the schemas of several types, keyed by full type name."""
    return {s.name: s for s in (message_schema(n) for n in names)}
