"""Recorded drives of the onboarding example's holonomic robot, written without ROS running.

``Wanderer`` is the example's policy (pure): one of four directions towards seeded random
waypoints inside the safe square, at random outside it. ``write_drive_log`` simulates it on
the holonomic world and writes what a recorder would have seen (``/odom`` Odometry,
``/cmd_vel_policy`` Twist, and ``/perturbations`` for shoves) to an MCAP file, serialized by
rclpy as the nodes publish; a few faults can be planted (a silent gap, commands that are no
action, odometry in another frame) to test what learning skips. Seeded: the same arguments
write the same messages.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Collection
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.worlds.holonomic import HolonomicParams, HolonomicWorld

FloatArray = NDArray[np.float64]

#: the example's actions, (vx, vy) per unit of cruise speed, in the spec's order
DIRECTIONS = {'E': (1.0, 0.0), 'W': (-1.0, 0.0), 'N': (0.0, 1.0), 'S': (0.0, -1.0)}


class Wanderer:
    """Drives towards seeded random waypoints in ``|x|, |y| <= area``, one axis at a time.

    Like a policy trained only inside the safe square, it knows nothing beyond ``trained``
    (``|x|`` or ``|y|`` larger): there it picks a direction at random, as the paper's RL-only
    robot does where its Q-table has no row.
    """

    def __init__(self, seed: int = 0, area: float = 0.8, reach: float = 0.1,
                 trained: float = 1.0) -> None:
        """Draw the first waypoint."""
        self._rng = np.random.default_rng(seed)
        self.area = area
        self.reach = reach
        self.trained = trained
        self.waypoint = self._draw()

    def _draw(self) -> FloatArray:
        point: FloatArray = self._rng.uniform(-self.area, self.area, 2)
        return point

    def choose(self, x: float, y: float) -> str:
        """Return the direction that closes the larger gap to the waypoint (a new one if near)."""
        if max(abs(x), abs(y)) > self.trained:
            return str(self._rng.choice(list(DIRECTIONS)))
        if math.hypot(self.waypoint[0] - x, self.waypoint[1] - y) < self.reach:
            self.waypoint = self._draw()
        dx, dy = self.waypoint[0] - x, self.waypoint[1] - y
        if abs(dx) >= abs(dy):
            return 'E' if dx > 0 else 'W'
        return 'N' if dy > 0 else 'S'


def write_drive_log(path: str | os.PathLike[str], *, steps: int = 300, seed: int = 0,
                    rate_hz: float = 10.0, cruise: float = 0.5, shove_every: int = 0,
                    start_ns: int = 1_700_000_000_000_000_000, gap_after: Collection[int] = (),
                    gap_s: float = 2.0, slow_at: Collection[int] = (),
                    bad_frame_at: Collection[int] = (), executed: bool = False) -> Path:
    """Simulate ``steps`` control steps of normal driving and write them as a recorder would.

    Faults: after each step in ``gap_after`` the log is silent for ``gap_s`` seconds; at the
    steps of ``slow_at`` the policy drives at 90% of cruise (near an action, but none); at the
    steps of ``bad_frame_at`` the odometry's frame is ``map`` instead of ``odom``.
    """
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from selfstab_ros.recording.writer import McapWriter, WriterConfig

    world = HolonomicWorld(HolonomicParams(dt=1.0 / rate_hz))
    world.reset(seed=seed)
    policy = Wanderer(seed)
    writer = McapWriter(path, WriterConfig(flush_interval=0.0))
    t_odom = writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    t_cmd = writer.add_topic('/cmd_vel_policy', 'geometry_msgs/msg/Twist')
    t_pert = writer.add_topic('/perturbations', 'std_msgs/msg/String')
    t_exec = writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist') if executed else None
    period = int(1e9 / rate_hz)
    t = start_ns
    shoves = 0
    for k in range(steps):
        s = world.state
        odom = Odometry()
        odom.header.stamp.sec, odom.header.stamp.nanosec = divmod(t, 1_000_000_000)
        odom.header.frame_id = 'map' if k in bad_frame_at else 'odom'
        odom.child_frame_id = 'base_link'
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(s[0]), float(s[1])
        odom.pose.pose.orientation.w = 1.0
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = float(s[2]), float(s[3])
        writer.write(t_odom, serialize_message(odom), t, t)
        vx, vy = DIRECTIONS[policy.choose(float(s[0]), float(s[1]))]
        cmd = np.array([vx, vy]) * cruise * (0.9 if k in slow_at else 1.0)
        twist = Twist()
        twist.linear.x, twist.linear.y = float(cmd[0]), float(cmd[1])
        writer.write(t_cmd, serialize_message(twist), t + 1_000_000, t + 1_000_000)
        if t_exec is not None:
            writer.write(t_exec, serialize_message(twist), t + 1_500_000, t + 1_500_000)
        world.step(cmd)
        if shove_every and (k + 1) % shove_every == 0:
            kick = world.shove()
            body = {'seq': shoves, 'stamp': t / 1e9, 'step': k + 1,
                    'delta_v': [float(v) for v in kick]}
            writer.write(t_pert, serialize_message(String(data=json.dumps(body))),
                         t + 2_000_000, t + 2_000_000)
            shoves += 1
        t += period + (int(gap_s * 1e9) if k in gap_after else 0)
    writer.close()
    return Path(path)
