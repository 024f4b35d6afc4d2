"""The onboarding example's robot stack: a holonomic base on Odometry + Twist, and its driver.

``HolonomicBridgeNode`` wraps the pure :class:`selfstab_ros.worlds.holonomic.HolonomicWorld`
as a robot base would look to ROS: it publishes ``odom`` (``nav_msgs/Odometry``: pose x, y and
velocity) and drives by ``cmd_vel`` (``geometry_msgs/Twist``, ``linear.x`` and ``linear.y`` in
m/s). Shoves (a sudden change of velocity, the perturbation) come every ``shove_every`` steps
or on ``~/shove``, each reported on ``perturbations`` (JSON with ``seq``). Leaving the yard
(``|x|`` or ``|y|`` beyond ``yard``) ends an episode: reported on ``episodes``, the robot starts
again. With ``lockstep`` it steps when the command answering the last odometry arrives (fast,
deterministic tests), else at ``rate_hz`` with the latest command, stopping when commands go
silent for ``cmd_timeout``.

``WanderNode`` is the learned policy's stand-in: on each odometry it drives one of four
directions (E, W, N, S at ``cruise`` m/s) towards seeded random waypoints inside the safe
square, and at random outside it (where it was never trained), publishing ``cmd_vel``.
docs/onboarding.md puts the supervisor between the two. What the two share with the
diff-drive base and its driver lives in ``sim_bridge/base_stack.py``.
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry

from selfstab_ros.paramspec import ParamSpec, qos_specs
from selfstab_ros.ros.executors import Executable, run_node
from selfstab_ros.testing.drives import DIRECTIONS, Wanderer
from selfstab_ros.worlds.holonomic import HolonomicParams, HolonomicWorld
from sim_bridge.base_stack import (
    BASE_QOS,
    DRIVER_QOS,
    RUN_PARAMETERS,
    STACK_TOPICS,
    STEPPING_PARAMETERS,
    BaseNode,
    DriverNode,
    mobile_base_stack,
    run_until_finished,
)

__all__ = ['BASE_PARAMETERS', 'BASE_QOS', 'STACK_TOPICS', 'WANDER_PARAMETERS', 'WANDER_QOS',
           'HolonomicBridgeNode', 'WanderNode', 'holonomic_stack', 'main',
           'run_until_finished', 'wander_main']

_BIG = 10**9
BASE_PARAMETERS: tuple[ParamSpec, ...] = (
    *STEPPING_PARAMETERS,
    ParamSpec('dt', 0.1, 'simulated seconds per step (the control period)', True, 1e-4, 10.0),
    ParamSpec('cmd_timeout', 0.5, 'lockstep: republish odometry after this long without a '
              'command; else: stop when commands are this old (s)', True, 0.001, 3600.0),
    ParamSpec('seed', 0, 'seeds start positions and shoves', True, 0, 2**31 - 1),
    ParamSpec('shove_every', 0, 'shove the robot every this many steps; 0: only on ~/shove',
              True, 0, _BIG),
    ParamSpec('shove_low', 1.0, 'smallest shove, m/s of velocity change', True, 0.0, 100.0),
    ParamSpec('shove_high', 2.0, 'largest shove, m/s of velocity change', True, 0.0, 100.0),
    ParamSpec('yard', 3.0, 'beyond |x| or |y| = yard the episode ends and the robot restarts',
              True, 0.01, 1e6),
    *RUN_PARAMETERS,
    ParamSpec('start_on_cmd', 1.0, 'lockstep: when commands already come before the first '
              'odometry (a supervisor stopping the robot until it has a state), publish it '
              'right after one, waiting at most this long (s); 0: on the timer', True, 0.0,
              60.0),
    *qos_specs(BASE_QOS),
)
#: The driver's topics with configurable QoS.
WANDER_QOS = DRIVER_QOS
WANDER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('seed', 0, 'seeds the waypoints', True, 0, 2**31 - 1),
    ParamSpec('cruise', 0.5, 'driving speed (m/s)', True, 0.0, 100.0),
    ParamSpec('area', 0.8, 'waypoints are drawn in |x|, |y| <= area', True, 0.0, 1e6),
    ParamSpec('reach', 0.1, 'a waypoint this close counts as reached', True, 1e-6, 1e6),
    *qos_specs(WANDER_QOS),
)


class HolonomicBridgeNode(BaseNode):
    """The simulated base (see the module docstring)."""

    PARAMETERS = BASE_PARAMETERS
    world: HolonomicWorld

    def __init__(self, node_name: str = 'holonomic_base', **kwargs: Any) -> None:
        """Declare parameters, build the world, create topics, the service and the timer."""
        super().__init__(node_name, **kwargs)
        self._cmd = np.zeros(2)
        self._cmd_mono = -math.inf

    def _make_world(self, p: dict[str, Any]) -> HolonomicWorld:
        return HolonomicWorld(HolonomicParams(
            dt=float(p['dt']), shove_speed=(float(p['shove_low']), float(p['shove_high']))))

    def _fill_odometry(self, msg: Odometry, state: np.ndarray) -> None:
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(state[0]), float(state[1])
        msg.pose.pose.orientation.w = 1.0
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(state[2]), float(state[3])

    def _command_of(self, msg: Twist) -> np.ndarray:
        return np.array([msg.linear.x, msg.linear.y], dtype=np.float64)

    def _hold(self, cmd: np.ndarray) -> None:
        self._cmd, self._cmd_mono = cmd, time.monotonic()

    def _timed_command(self) -> np.ndarray:
        silent = time.monotonic() - self._cmd_mono > float(self.p['cmd_timeout'])
        return np.zeros(2) if silent else self._cmd  # silent commands: stand still

    def _shove(self, state: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        kick = self.world.shove()
        return ({'delta_v': [float(v) for v in kick],
                 'state': [float(v) for v in self.world.state]}, state)


class WanderNode(DriverNode):
    """Drives E/W/N/S towards seeded random waypoints inside the safe square (the policy)."""

    PARAMETERS = WANDER_PARAMETERS

    def __init__(self, node_name: str = 'wander', **kwargs: Any) -> None:
        """Declare parameters and create the odometry subscription and the command publisher."""
        super().__init__(node_name, **kwargs)
        self.wanderer = Wanderer(int(self.p['seed']), float(self.p['area']),
                                 float(self.p['reach']))

    def _drive(self, msg: Odometry, out: Twist) -> None:
        pos = msg.pose.pose.position
        vx, vy = DIRECTIONS[self.wanderer.choose(pos.x, pos.y)]
        out.linear.x, out.linear.y = vx * self.p['cruise'], vy * self.p['cruise']


def main(args: list[str] | None = None) -> None:
    """Run the simulated base until shutdown (``--help`` lists its parameters)."""
    run_node('holonomic_base', HolonomicBridgeNode, args, executable=Executable(
        'holonomic_base', 'A simulated holonomic base: odom (Odometry) out, cmd_vel (Twist) '
        'in, shoves reported on perturbations. See docs/onboarding.md.', BASE_PARAMETERS))


def wander_main(args: list[str] | None = None) -> None:
    """Run the wandering driver until shutdown (``--help`` lists its parameters)."""
    run_node('wander', WanderNode, args, executable=Executable(
        'wander', "The onboarding example's stand-in for a learned policy: cmd_vel towards "
        'random waypoints inside the safe square, at random outside it. See '
        'docs/onboarding.md.', WANDER_PARAMETERS))


def holonomic_stack(harness: Any, params_file: str, **options: Any) -> dict[str, Any]:
    """The example's stack (``base_stack.mobile_base_stack``, its ``options``), this driver.

    Returns the nodes by role: ``base``, ``wander``, ``supervisor`` and, with ``record``,
    ``recorder``.
    """
    return mobile_base_stack(harness, params_file, HolonomicBridgeNode, WanderNode, 'wander',
                             **options)


if __name__ == '__main__':
    main()
