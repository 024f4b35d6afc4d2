"""The second onboarding example's robot stack: a differential-drive base and its driver.

``DiffDriveBaseNode`` (node ``diffdrive_base``) wraps the pure
:class:`selfstab_ros.worlds.diffdrive.DiffDriveWorld` as a TurtleBot-like base looks to ROS: it
publishes ``odom`` (``nav_msgs/Odometry``: the pose with the heading as an orientation
quaternion about z, and ``twist.twist.linear.x`` / ``angular.z``) and drives by ``cmd_vel``
(``geometry_msgs/Twist``, ``linear.x`` in m/s and ``angular.z`` in rad/s) with bounded
accelerations. Like a real base driver it brakes to rest when commands stop coming: in lock
step (``lockstep``, fast deterministic runs) it steps when the command answering the last
odometry arrives; otherwise it steps at ``rate_hz`` and a command older than ``cmd_timeout``
counts as zero. Shoves (the perturbation) come every ``shove_every`` steps or on ``~/shove``:
each moves the base to a landing drawn from a generator of its own (the same landings in every
run of a seed, whatever the robot did between them) and is reported on ``perturbations``.
Leaving the yard ends an episode (reported on ``episodes``); the base restarts inside Z.

``WaypointDriverNode`` (node ``waypoint_driver``) is the learned policy's stand-in
(:class:`~selfstab_ros.worlds.diffdrive.WaypointPolicy`): on each odometry it turns towards a
seeded waypoint inside Z and drives to it, at random outside Z, publishing ``cmd_vel``. What
the two share with the holonomic base and its driver lives in ``sim_bridge/base_stack.py``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry

from selfstab_ros.paramspec import ParamSpec, qos_specs
from selfstab_ros.ros.executors import Executable, run_node
from selfstab_ros.worlds.diffdrive import (
    ACTIONS,
    DiffDriveParams,
    DiffDriveWorld,
    WaypointPolicy,
)
from sim_bridge.base_stack import (
    BASE_QOS,
    DRIVER_QOS,
    RUN_PARAMETERS,
    STACK_TOPICS,
    STEPPING_PARAMETERS,
    BaseNode,
    DriverNode,
    mobile_base_stack,
)

__all__ = ['BASE_PARAMETERS', 'BASE_QOS', 'DRIVER_PARAMETERS', 'DRIVER_QOS', 'STACK_TOPICS',
           'DiffDriveBaseNode', 'WaypointDriverNode', 'diffdrive_stack', 'driver_main', 'main',
           'yaw_of', 'yaw_to_quaternion']

_BIG = 10**9
_DEFAULT = DiffDriveParams()
BASE_PARAMETERS: tuple[ParamSpec, ...] = (
    *STEPPING_PARAMETERS,
    ParamSpec('dt', _DEFAULT.dt, 'simulated seconds per step (the control period)', True,
              1e-4, 10.0),
    ParamSpec('cmd_timeout', _DEFAULT.cmd_timeout, 'a command older than this counts as zero '
              '(the base brakes); lockstep: republish odometry after this long without one (s)',
              True, 0.001, 3600.0),
    ParamSpec('linear_accel', _DEFAULT.linear_accel, 'largest |dv/dt| (m/s^2)', True, 1e-3,
              100.0),
    ParamSpec('angular_accel', _DEFAULT.angular_accel, 'largest |dw/dt| (rad/s^2)', True, 1e-3,
              100.0),
    ParamSpec('seed', 0, 'seeds start poses and shove landings', True, 0, 2**31 - 1),
    ParamSpec('shove_every', 0, 'shove the base every this many steps; 0: only on ~/shove',
              True, 0, _BIG),
    ParamSpec('shove_low', _DEFAULT.shove_band[0], 'a shove lands at least this far (m, '
              'Chebyshev) from the origin', True, 0.0, 100.0),
    ParamSpec('shove_high', _DEFAULT.shove_band[1], 'and at most this far (m)', True, 0.0,
              100.0),
    ParamSpec('shove_speed', _DEFAULT.shove_speed, 'a shove leaves a forward speed up to '
              'this (m/s)', True, 0.0, 100.0),
    ParamSpec('shove_spin', _DEFAULT.shove_spin, 'and a turn rate up to this (rad/s)', True,
              0.0, 100.0),
    ParamSpec('yard', 3.0, 'beyond |x| or |y| = yard the episode ends and the base restarts',
              True, 0.01, 1e6),
    *RUN_PARAMETERS,
    ParamSpec('start_on_cmd', 1.0, 'lockstep: when commands already come before the first '
              'odometry, publish it right after one, waiting at most this long (s); 0: on the '
              'timer', True, 0.0, 60.0),
    *qos_specs(BASE_QOS),
)
DRIVER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('seed', 0, 'seeds the waypoints and the random actions outside Z', True, 0,
              2**31 - 1),
    ParamSpec('cruise', _DEFAULT.cruise, 'forward speed of forward and back (m/s)', True, 0.0,
              100.0),
    ParamSpec('turn_rate', _DEFAULT.turn_rate, 'turn rate of left and right (rad/s)', True,
              0.0, 100.0),
    ParamSpec('area', 0.7, 'waypoints are drawn in |x|, |y| <= area', True, 0.0, 1e6),
    *qos_specs(DRIVER_QOS),
)


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The (x, y, z, w) quaternion of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def yaw_of(msg: Odometry) -> float:
    """The heading (rotation about z) of an odometry message's orientation."""
    q = msg.pose.pose.orientation
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class DiffDriveBaseNode(BaseNode):
    """The simulated differential-drive base (see the module docstring)."""

    PARAMETERS = BASE_PARAMETERS
    world: DiffDriveWorld

    def __init__(self, node_name: str = 'diffdrive_base', **kwargs: Any) -> None:
        """Declare parameters, build the world, create topics, the service and the timer."""
        super().__init__(node_name, **kwargs)
        self._landings = np.random.default_rng(int(self.p['seed']) + 1)
        self._cmd: np.ndarray | None = None  # the fresh command of this period, if one came

    def _make_world(self, p: dict[str, Any]) -> DiffDriveWorld:
        return DiffDriveWorld(DiffDriveParams(
            dt=float(p['dt']), cmd_timeout=float(p['cmd_timeout']),
            linear_accel=float(p['linear_accel']), angular_accel=float(p['angular_accel']),
            shove_band=(float(p['shove_low']), float(p['shove_high'])),
            shove_speed=float(p['shove_speed']), shove_spin=float(p['shove_spin'])))

    def _fill_odometry(self, msg: Odometry, state: np.ndarray) -> None:
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(state[0]), float(state[1])
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(float(state[2]))
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(state[3]), float(state[4])

    def _command_of(self, msg: Twist) -> np.ndarray:
        return np.array([msg.linear.x, msg.angular.z], dtype=np.float64)

    def _hold(self, cmd: np.ndarray) -> None:
        self._cmd = cmd

    def _timed_command(self) -> np.ndarray | None:
        cmd, self._cmd = self._cmd, None  # no fresh command this period: the world ages it
        return cmd

    def _shove(self, state: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        landing = self.world.shove(self.world.random_landing(self._landings))
        return {'landing': [float(v) for v in landing]}, landing


class WaypointDriverNode(DriverNode):
    """Drives towards seeded waypoints inside Z, at random outside it (the policy)."""

    PARAMETERS = DRIVER_PARAMETERS

    def __init__(self, node_name: str = 'waypoint_driver', **kwargs: Any) -> None:
        """Declare parameters and create the odometry subscription and the command publisher."""
        super().__init__(node_name, **kwargs)
        self.policy = WaypointPolicy(int(self.p['seed']), area=float(self.p['area']))
        cruise, turn = float(self.p['cruise']), float(self.p['turn_rate'])
        self._twists = {'forward': (cruise, 0.0), 'back': (-cruise, 0.0), 'left': (0.0, turn),
                        'right': (0.0, -turn), 'brake': (0.0, 0.0)}

    def _drive(self, msg: Odometry, out: Twist) -> None:
        pos, twist = msg.pose.pose.position, msg.twist.twist
        state = np.array([pos.x, pos.y, yaw_of(msg), twist.linear.x, twist.angular.z])
        out.linear.x, out.angular.z = self._twists[ACTIONS[self.policy.choose(state)]]


def main(args: list[str] | None = None) -> None:
    """Run the simulated base until shutdown (``--help`` lists its parameters)."""
    run_node('diffdrive_base', DiffDriveBaseNode, args, executable=Executable(
        'diffdrive_base', 'A simulated differential-drive base: odom (Odometry, the heading '
        'as a quaternion) out, cmd_vel (Twist linear.x, angular.z) in, shoves reported on '
        'perturbations. See docs/onboarding.md.', BASE_PARAMETERS))


def driver_main(args: list[str] | None = None) -> None:
    """Run the waypoint driver until shutdown (``--help`` lists its parameters)."""
    run_node('waypoint_driver', WaypointDriverNode, args, executable=Executable(
        'waypoint_driver', "The diff-drive example's stand-in for a learned policy: cmd_vel "
        'towards waypoints inside the safe square, at random outside it. See '
        'docs/onboarding.md.', DRIVER_PARAMETERS))


def diffdrive_stack(harness: Any, params_file: str, **options: Any) -> dict[str, Any]:
    """The example's stack (``base_stack.mobile_base_stack``, its ``options``), this driver.

    Returns the nodes by role: ``base``, ``driver``, ``supervisor`` and, with ``record``,
    ``recorder``.
    """
    return mobile_base_stack(harness, params_file, DiffDriveBaseNode, WaypointDriverNode,
                             'driver', **options)


if __name__ == '__main__':
    main()
