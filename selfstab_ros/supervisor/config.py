"""What a supervisor runs, as it says on its ``~/config`` topic, and reading that back.

The node publishes one JSON document (``std_msgs/String``, transient local, so a late
subscriber and a recorder get the last one) on activation, after every accepted parameter
change, when a model is loaded, when learning starts or stops and when the model is saved
(docs/interfaces.md). It holds every parameter as the node has it (``commands.*`` and
``qos.*`` included), the resolved topics, the model's identity (file, content digest, format
version, |Psi|, transitions) and the package version, so a log recorded with it says how to
reproduce the supervisor: the what-if and learning from logs read it back
(:func:`read_config`) when no params file is given. Pure: no rclpy.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from selfstab_ros import __version__
from selfstab_ros.core.errors import ConfigError, SelfStabError

#: the ``format`` field of a config document, and its version
FORMAT = 'selfstab-supervisor-config'
VERSION = 1
#: the config topic, relative to the node (``~/config``)
TOPIC = '~/config'
#: the supervisor's topics named in the document (relative names, before remapping)
TOPICS = ('state', 'nominal_cmd', 'cmd', 'supervisor_events')


def file_digest(path: str | os.PathLike[str]) -> str:
    """Return ``sha256:<hex>`` of a file's content (OSError when it cannot be read)."""
    sha = hashlib.sha256()
    with open(path, 'rb') as fh:
        for block in iter(lambda: fh.read(1 << 20), b''):
            sha.update(block)
    return f'sha256:{sha.hexdigest()}'


def model_identity(path: str, model: Any) -> dict[str, Any]:
    """Return the identity of a model loaded from ``path``: what the config document holds.

    ``path`` the file as loaded (resolved), ``digest`` its content digest and
    ``format_version`` its header's (None where the file cannot be read now), and of the
    loaded model ``psi`` (|Psi|) and ``transitions`` (Omega's count).
    """
    from selfstab_ros.core.model import FORMAT_NAME, READABLE_VERSIONS
    from selfstab_ros.core.npzfile import read_npz

    out: dict[str, Any] = {'path': str(path), 'digest': None, 'format_version': None}
    try:
        out['digest'] = file_digest(path)
        out['format_version'] = read_npz(path, 'model', lambda r: r.header(
            FORMAT_NAME, READABLE_VERSIONS)['version'])
    except (OSError, SelfStabError):
        pass
    if model is not None:
        out['psi'] = len(model.visited)
        out['transitions'] = int(model.omega.transitions.sum())
    return out


def _plain(value: Any) -> Any:
    """A parameter value as JSON holds it (arrays as lists)."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    try:
        return [_plain(v) for v in value]
    except TypeError:
        return str(value)


def config_document(*, seq: int, stamp: float, why: str, node: str,
                    parameters: Mapping[str, Any], topics: Mapping[str, str],
                    model: Mapping[str, Any] | None, learning: Mapping[str, Any]) -> str:
    """Return the JSON text of one config document (see the module docstring).

    ``why``: ``configured``, ``activated``, ``parameters``, ``saved``; ``learning``: whether
    the node learns now and what it learned since the model was loaded.
    """
    return json.dumps({
        'seq': seq, 'stamp': stamp, 'format': FORMAT, 'version': VERSION, 'why': why,
        'node': node, 'package_version': __version__,
        'parameters': {k: _plain(v) for k, v in sorted(parameters.items())},
        'topics': dict(topics), 'model': dict(model) if model is not None else None,
        'learning': dict(learning)})


@dataclass(frozen=True)
class SupervisorConfig:
    """One config document as a supervisor published it (see :func:`config_document`)."""

    node: str
    why: str
    parameters: dict[str, Any]
    topics: dict[str, str] = field(default_factory=dict)
    model: dict[str, Any] | None = None
    learning: dict[str, Any] = field(default_factory=dict)
    package_version: str = ''
    stamp: float = math.nan

    @classmethod
    def from_json(cls, text: str) -> SupervisorConfig:
        """Parse one document.

        Raises:
            ConfigError: for text that is not such a document (of a version this reads).

        """
        try:
            body = json.loads(text)
        except ValueError as exc:
            raise ConfigError(f'a supervisor config that is not JSON: {exc}') from None
        if not isinstance(body, dict) or body.get('format') != FORMAT:
            raise ConfigError('not a supervisor config document')
        if body.get('version') != VERSION:
            raise ConfigError(f'supervisor config version {body.get("version")!r}; this build '
                              f'reads {VERSION}')
        params = body.get('parameters')
        if not isinstance(params, dict):
            raise ConfigError('a supervisor config without parameters')
        topics: dict[str, Any] = body.get('topics') or {}
        model = body.get('model')
        learning: dict[str, Any] = body.get('learning') or {}
        if not (isinstance(topics, dict) and isinstance(learning, dict)
                and isinstance(model, (dict, type(None)))):
            raise ConfigError('a supervisor config whose topics, model or learning are no '
                              'mappings')
        stamp = body.get('stamp')
        return cls(str(body.get('node', '')), str(body.get('why', '')), dict(params),
                   {str(k): str(v) for k, v in topics.items()}, model, dict(learning),
                   str(body.get('package_version', '')),
                   float(stamp) if isinstance(stamp, (int, float)) else math.nan)

    def model_check(self, path: str | os.PathLike[str]) -> str:
        """Return a warning when the model file at ``path`` is not the one the node loaded.

        '' when the digests agree (or the node named no digest).
        """
        if not self.model or not self.model.get('digest'):
            return ''
        try:
            digest = file_digest(path)
        except OSError as exc:
            return f'cannot read {path} to compare it with the model the supervisor ran: {exc}'
        if digest == self.model['digest']:
            return ''
        return (f'the model {Path(path)} ({digest[:19]}...) is not the one {self.node} ran: '
                f'{self.model.get("path")} ({str(self.model["digest"])[:19]}...)')


__all__ = ['FORMAT', 'TOPIC', 'TOPICS', 'VERSION', 'SupervisorConfig', 'config_document',
           'file_digest', 'model_identity']
