"""``selfstab replay``: republish an MCAP log like ``ros2 bag play``, or run a what-if offline.

``selfstab replay LOG [--rate 2] [--loop] [--topics /state /cmd] [--clock 100]
[--start-offset S] [--duration S] [--start-paused] [--ros-args -r /from:=/to]`` publishes each
recorded message (raw CDR, no re-serialization) in log-time order across all topics and files,
at its log time scaled by the rate, with the recorded QoS where it is known, flow-controlled
against reliable subscribers, and optionally ``/clock`` (``player.py``). LOG is a ``.mcap``
(with its split files), a rosbag2 bag folder or its ``metadata.yaml``.

``selfstab replay run.mcap --what-if model.npz [--png timeline.png] [--json]`` runs the model's
Stabilizer over the recorded states without ROS (``whatif.py``) and prints the report.

``selfstab replay run.mcap --info`` prints what the file holds and what was lost if damaged.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable

from selfstab_ros.recording.bag import Log
from selfstab_ros.ros.player import Player, PlayOptions, ReplayStats

__all__ = ['damage_lines', 'describe', 'recorder_line', 'republish']


def recorder_line(status: str) -> str:
    """One line from the recorder's stored summary: drops and incompatible-QoS events."""
    try:
        s = json.loads(status)
        incompatible = {t['topic']: t.get('incompatible_qos', 0) for t in s.get('topics', [])
                        if t.get('incompatible_qos')}
        line = (f'received {s["received"]}, written {s["written"]}, dropped {s["dropped"]}, '
                f'incompatible QoS events {s.get("incompatible_qos", 0)}')
    except (ValueError, KeyError, TypeError, AttributeError):
        return f'unreadable status record {status[:80]!r}'
    if incompatible:
        line += ' (' + ', '.join(f'{k}: {v}' for k, v in sorted(incompatible.items())) + ')'
    return line


def describe(log: Log) -> str:
    """Return what ``selfstab replay --info`` prints: the report, topics, sequences, recorder."""
    lines = [log.report.describe()]
    for ch in sorted(log.channels.values(), key=lambda c: c.topic):
        lines.append(f'  topic {ch.topic} [{ch.type or "?"}] {ch.message_encoding} '
                     f'hash={ch.metadata.get("topic_type_hash", "") or "-"}')
    for topic, (first, last, n) in sorted(log.sequence_summary().items()):
        inside = last - first + 1 - n
        lines.append(f'  seq on {topic}: {first}..{last}, {n} messages, {inside} missing '
                     'inside that range')
    for rec in log.recordings:
        if rec.report.recorder_status:
            lines.append(f'  recorder ({rec.path.name}): '
                         + recorder_line(rec.report.recorder_status))
    return '\n'.join(lines)


def damage_lines(log: Log, allow: bool) -> list[str]:
    """Return the warning and problem lines of a damaged log (none when it is not damaged)."""
    if not log.report.damaged:
        return []
    problems = log.report.problems
    lines = [f'warning: {log.path} is DAMAGED ({len(problems)} problem(s)); '
             + ('reading what is readable (--allow-damaged)' if allow else
                'pass --allow-damaged to use it anyway')]
    return lines + [f'damage: {p}' for p in problems[:20]]


def republish(log: Log, options: PlayOptions, ros_args: list[str] | None = None, *,
              delay: float = 0.0,
              on_ready: Callable[[str], None] | None = None) -> ReplayStats | None:
    """Publish the log on a ``selfstab_replay`` node of its own rclpy context; return the stats.

    ``on_ready(node_name)`` runs before playing (after ``delay`` seconds); None is returned
    when Ctrl-C or an external shutdown ended the playback.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node

    rclpy.init(args=ros_args or None)
    node = Node('selfstab_replay')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        player = Player(log, node, options, executor)
        if delay > 0:
            time.sleep(delay)
        if on_ready is not None:
            on_ready(node.get_fully_qualified_name())
        return player.play()
    except (KeyboardInterrupt, ExternalShutdownException):
        return None
    except Exception:  # after SIGINT/SIGTERM rclpy's calls fail with RCLError: stop quietly
        if node.context.ok():
            raise
        return None
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
