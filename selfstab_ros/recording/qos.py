"""QoS profiles as rosbag2 stores them: the ``offered_qos_profiles`` YAML of an MCAP channel.

rosbag2 (Jazzy, metadata version 9) writes a YAML sequence, one mapping per publisher, with the
policies as lower-case names (``keep_last``, ``reliable``, ``volatile``, ``automatic``,
``unknown``...) and durations as ``{sec, nsec}``; infinity is ``{sec: 9223372036, nsec:
854775807}`` (RMW_DURATION_INFINITE). This module is pure; the node converts rclpy profiles.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from selfstab_ros.core.errors import ConfigError

#: RMW_DURATION_INFINITE as rosbag2 serializes it.
INFINITE = (9223372036, 854775807)

_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
               5: 'best_available'}


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile, in rosbag2's vocabulary."""

    history: str = 'unknown'
    depth: int = 0
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: str = 'automatic'
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Return the mapping rosbag2 writes for this profile (keys in rosbag2's order)."""
        def duration(d: tuple[int, int]) -> dict[str, int]:
            return {'sec': int(d[0]), 'nsec': int(d[1])}
        return {
            'history': self.history, 'depth': int(self.depth),
            'reliability': self.reliability, 'durability': self.durability,
            'deadline': duration(self.deadline), 'lifespan': duration(self.lifespan),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': duration(self.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions),
        }


def _duration_from_ns(ns: int) -> tuple[int, int]:
    # Recorded as the middleware reports it: 0 is "unspecified", anything at or beyond
    # RMW_DURATION_INFINITE is written as infinity, as rosbag2 does.
    if ns < 0 or ns >= INFINITE[0] * 10**9 + INFINITE[1]:
        return INFINITE
    return (ns // 10**9, ns % 10**9)


def profile_from_policies(history: int, depth: int, reliability: int, durability: int,
                          deadline_ns: int, lifespan_ns: int, liveliness: int,
                          lease_ns: int, avoid_ros_namespace_conventions: bool) -> QosProfile:
    """Build a profile from rmw enum values and durations in nanoseconds (as rclpy gives them)."""
    return QosProfile(
        _HISTORY.get(int(history), 'unknown'), int(depth),
        _RELIABILITY.get(int(reliability), 'unknown'), _DURABILITY.get(int(durability), 'unknown'),
        _duration_from_ns(deadline_ns), _duration_from_ns(lifespan_ns),
        _LIVELINESS.get(int(liveliness), 'unknown'), _duration_from_ns(lease_ns),
        bool(avoid_ros_namespace_conventions))


def dump_offered_qos(profiles: list[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` YAML string for a channel (``''`` for no profiles)."""
    if not profiles:
        return ''
    return yaml.safe_dump([p.to_dict() for p in profiles], sort_keys=False,
                          default_flow_style=False)


def parse_offered_qos(text: str) -> list[QosProfile]:
    """Parse an ``offered_qos_profiles`` string written by rosbag2 (v9) or by this package.

    Raises:
        ConfigError: the text is not such a YAML sequence.

    """
    if not text.strip():
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'offered_qos_profiles is not YAML: {exc}') from None
    if not isinstance(data, list):
        raise ConfigError('offered_qos_profiles is not a YAML sequence')
    out = []
    for item in data:
        if not isinstance(item, dict):
            raise ConfigError(f'offered QoS profile {item!r} is not a mapping')

        def dur(key: str, item: dict[str, Any] = item) -> tuple[int, int]:
            d = item.get(key) or {}
            return (int(d.get('sec', INFINITE[0])), int(d.get('nsec', INFINITE[1])))

        def name(key: str, table: dict[int, str], default: str,
                 item: dict[str, Any] = item) -> str:
            v = item.get(key, default)
            return table.get(v, 'unknown') if isinstance(v, int) else str(v)

        out.append(QosProfile(
            name('history', _HISTORY, 'unknown'), int(item.get('depth', 0)),
            name('reliability', _RELIABILITY, 'reliable'),
            name('durability', _DURABILITY, 'volatile'), dur('deadline'), dur('lifespan'),
            name('liveliness', _LIVELINESS, 'automatic'), dur('liveliness_lease_duration'),
            bool(item.get('avoid_ros_namespace_conventions', False))))
    return out
