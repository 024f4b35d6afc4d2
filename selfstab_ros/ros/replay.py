"""``selfstab replay``: republish an MCAP log like ``ros2 bag play``, or run a what-if offline.

``selfstab replay LOG [--rate 2] [--loop] [--topics /state /cmd] [--clock 100]
[--start-offset S] [--duration S] [--start-paused] [--ros-args -r /from:=/to]`` publishes each
recorded message (raw CDR, no re-serialization) in log-time order across all topics and files,
at its log time scaled by the rate, with the recorded QoS where it is known, flow-controlled
against reliable subscribers, and optionally ``/clock`` (``player.py``). LOG is a ``.mcap``
(with its split files), a rosbag2 bag folder or its ``metadata.yaml``.

``selfstab replay run.mcap --what-if model.npz [--png timeline.png] [--json]`` runs the model's
Stabilizer over the recorded states without ROS (``whatif.py``) and prints the report.

``selfstab replay run.mcap --info`` prints what the file holds, in the shape of ``ros2 bag
info``, and what was lost if it is damaged.
"""
from __future__ import annotations

import time
from collections.abc import Callable

from selfstab_ros.recording.bag import Log
from selfstab_ros.recording.damage import allowed_line, refusal
from selfstab_ros.recording.info import info_text, recorder_line
from selfstab_ros.ros.player import Player, PlayOptions, ReplayStats

__all__ = ['damage_lines', 'describe', 'recorder_line', 'republish']


def describe(log: Log) -> str:
    """Return what ``selfstab replay --info`` prints (``recording.info.info_text``)."""
    return info_text(log)


def damage_lines(log: Log, allow: bool) -> list[str]:
    """Return the lines about a damaged log (none when it is not): the refusal, or the warning.

    Without ``allow``: one error line (:mod:`selfstab_ros.recording.damage`); with it, the
    warning and each problem.
    """
    problems = log.report.problems
    if not log.report.damaged:
        return []
    if not allow:
        return [f'error: {refusal(log.path, problems)}']
    return [f'warning: {allowed_line(log.path, problems)}'] + [f'damage: {p}'
                                                                for p in problems[:20]]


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
