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
seeded waypoint inside Z and drives to it, at random outside Z, publishing ``cmd_vel``.
"""
from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from selfstab_ros.paramspec import ParamSpec, QosDefault, qos_specs, read_qos
from selfstab_ros.ros.executors import Executable, run_node
from selfstab_ros.ros.params import declare_all, qos_profile
from selfstab_ros.worlds.diffdrive import (
    ACTIONS,
    DiffDriveParams,
    DiffDriveWorld,
    WaypointPolicy,
)
from sim_bridge.start_gate import StartGate

_BIG = 10**9
_DEFAULT = DiffDriveParams()
#: The base's topics with configurable QoS (``qos.<topic>.*``).
BASE_QOS = {'odom': QosDefault(10), 'cmd_vel': QosDefault(10),
            'perturbations': QosDefault(100), 'episodes': QosDefault(100)}
BASE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('lockstep', True, 'step when the command answering the last odometry arrives',
              True),
    ParamSpec('rate_hz', 10.0, 'stepping rate without lockstep', True, 0.1, 1000.0),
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
    ParamSpec('max_steps', 0, 'stop stepping after this many steps (the last odometry stays '
              'published); 0: never', True, 0, _BIG),
    ParamSpec('wait_for_subscribers', 1, 'start once odom has this many subscribers and '
              'cmd_vel a publisher', True, 0, 100),
    ParamSpec('start_delay', 0.3, 'then wait this long (s) so every node matched every topic',
              True, 0.0, 60.0),
    ParamSpec('start_on_cmd', 1.0, 'lockstep: when commands already come before the first '
              'odometry, publish it right after one, waiting at most this long (s); 0: on the '
              'timer', True, 0.0, 60.0),
    *qos_specs(BASE_QOS),
)
#: The driver's topics with configurable QoS.
DRIVER_QOS = {'odom': QosDefault(10), 'cmd_vel': QosDefault(10)}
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


class DiffDriveBaseNode(Node):
    """The simulated differential-drive base (see the module docstring)."""

    def __init__(self, node_name: str = 'diffdrive_base', **kwargs: Any) -> None:
        """Declare parameters, build the world, create topics, the service and the timer."""
        super().__init__(node_name, **kwargs)
        p = declare_all(self, BASE_PARAMETERS)
        qos = {t: qos_profile(q) for t, q in read_qos(p, BASE_QOS).items()}
        self.p = p
        self.world = DiffDriveWorld(DiffDriveParams(
            dt=float(p['dt']), cmd_timeout=float(p['cmd_timeout']),
            linear_accel=float(p['linear_accel']), angular_accel=float(p['angular_accel']),
            shove_band=(float(p['shove_low']), float(p['shove_high'])),
            shove_speed=float(p['shove_speed']), shove_spin=float(p['shove_spin'])))
        self.world.reset(seed=int(p['seed']))
        self._landings = np.random.default_rng(int(p['seed']) + 1)
        self._odom_pub = self.create_publisher(Odometry, 'odom', qos['odom'])
        self._pert_pub = self.create_publisher(String, 'perturbations', qos['perturbations'])
        self._episode_pub = self.create_publisher(String, 'episodes', qos['episodes'])
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd, qos['cmd_vel'])
        self.create_service(Trigger, '~/shove', self._on_shove)
        self.steps = 0
        self.finished = False
        self.episode = 0
        self.shoves = 0
        self._shove_requested = False
        self._episode_seq = 0
        self._gate = StartGate(float(p['start_delay']), float(p['start_on_cmd']),
                               bool(p['lockstep']))
        self._awaiting = False
        self._published_ns = 0
        self._published_mono = 0.0
        self._cmd: np.ndarray | None = None  # the fresh command of this period, if one came
        period = 0.01 if p['lockstep'] else 1.0 / float(p['rate_hz'])
        self._timer = self.create_timer(period, self._on_timer)

    def _publish(self) -> None:
        s = self.world.state
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(s[0]), float(s[1])
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(float(s[2]))
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(s[3]), float(s[4])
        self._published_ns = time.time_ns()
        self._published_mono = time.monotonic()
        self._odom_pub.publish(msg)
        self._awaiting = bool(self.p['lockstep'])

    def _report(self, pub: Any, body: dict[str, Any], seq: int) -> None:
        body = {'seq': seq, 'stamp': self.get_clock().now().nanoseconds / 1e9, **body}
        pub.publish(String(data=json.dumps(body)))

    def _step(self, cmd: np.ndarray | None) -> None:
        state = self.world.step(cmd)
        self.steps += 1
        every = int(self.p['shove_every'])
        if self._shove_requested or (every and self.steps % every == 0):
            self._shove_requested = False
            landing = self.world.shove(self.world.random_landing(self._landings))
            self._report(self._pert_pub, {'step': self.steps, 'episode': self.episode,
                                          'landing': [float(v) for v in landing]}, self.shoves)
            self.shoves += 1
            state = landing
        yard = float(self.p['yard'])
        if np.any(np.abs(state[:2]) > yard):
            self._report(self._episode_pub, {'episode': self.episode, 'outcome': 'left the '
                                             'yard', 'steps': self.steps,
                                             'state': [float(v) for v in state]},
                         self._episode_seq)
            self._episode_seq += 1
            self.episode += 1
            self.world.reset()
        if self.p['max_steps'] and self.steps >= self.p['max_steps']:
            self.finished = True
        self._publish()
        if self.finished:
            self._awaiting = False

    def _on_timer(self) -> None:
        if self.finished:
            return
        if not self._gate.started:
            n = int(self.p['wait_for_subscribers'])
            ready = n == 0 or (self.count_subscribers('odom') >= n
                               and self.count_publishers('cmd_vel') >= 1)
            if self._gate.on_timer(time.monotonic(), ready):
                self._publish()
            return
        if self.p['lockstep']:
            if self._awaiting and time.monotonic() - self._published_mono > self.p['cmd_timeout']:
                self._publish()  # nobody answered: say where we are again
            return
        cmd, self._cmd = self._cmd, None  # no fresh command this period: the world ages it
        self._step(cmd)

    def _on_cmd(self, msg: Twist, info: Any) -> None:
        if self.finished:
            return
        cmd = np.array([msg.linear.x, msg.angular.z], dtype=np.float64)
        if not np.all(np.isfinite(cmd)):
            self.get_logger().warning(f'ignoring a non-finite cmd_vel {cmd.tolist()}',
                                      throttle_duration_sec=1.0)
            return
        if not self.p['lockstep']:
            self._cmd = cmd
            return
        if not self._gate.started:
            if self._gate.on_cmd(time.monotonic()):
                self._publish()
            return
        source = info.get('source_timestamp', 0) if isinstance(info, dict) else 0
        if not self._awaiting or (source and source < self._published_ns):
            return  # not the answer to the odometry just published
        self._awaiting = False
        self._step(cmd)

    def _on_shove(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self._shove_requested = True
        response.success = True
        response.message = 'a shove comes with the next step'
        return response


class WaypointDriverNode(Node):
    """Drives towards seeded waypoints inside Z, at random outside it (the policy)."""

    def __init__(self, node_name: str = 'waypoint_driver', **kwargs: Any) -> None:
        """Declare parameters and create the odometry subscription and the command publisher."""
        super().__init__(node_name, **kwargs)
        p = declare_all(self, DRIVER_PARAMETERS)
        qos = {t: qos_profile(q) for t, q in read_qos(p, DRIVER_QOS).items()}
        self.p = p
        self.policy = WaypointPolicy(int(p['seed']), area=float(p['area']))
        cruise, turn = float(p['cruise']), float(p['turn_rate'])
        self._twists = {'forward': (cruise, 0.0), 'back': (-cruise, 0.0), 'left': (0.0, turn),
                        'right': (0.0, -turn), 'brake': (0.0, 0.0)}
        self._pub = self.create_publisher(Twist, 'cmd_vel', qos['cmd_vel'])
        self.create_subscription(Odometry, 'odom', self._on_odom, qos['odom'])
        self.commands = 0

    def _on_odom(self, msg: Odometry) -> None:
        pos, twist = msg.pose.pose.position, msg.twist.twist
        state = np.array([pos.x, pos.y, yaw_of(msg), twist.linear.x, twist.angular.z])
        v, w = self._twists[ACTIONS[self.policy.choose(state)]]
        out = Twist()
        out.linear.x, out.angular.z = v, w
        self._pub.publish(out)
        self.commands += 1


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


if __name__ == '__main__':
    main()


#: the topics the example records
STACK_TOPICS = ('odom', 'cmd_vel_policy', 'cmd_vel', 'supervisor_events', 'perturbations',
                'episodes')


def diffdrive_stack(harness: Any, params_file: str, *, base: dict[str, Any] | None = None,
                    supervisor: dict[str, Any] | None = None, record: str | None = None,
                    seed: int = 0) -> dict[str, Any]:
    """Compose the example's stack on a harness executor (in-process, one context).

    base -> ``odom`` -> driver -> ``cmd_vel_policy`` -> supervisor (``--params-file``,
    remapped ``state:=odom nominal_cmd:=cmd_vel_policy cmd:=cmd_vel``) -> ``cmd_vel`` -> base;
    a recorder writes ``STACK_TOPICS`` to ``record`` when given. ``base`` and ``supervisor``
    are parameter overrides. Returns the nodes by role.
    """
    from rclpy.parameter import Parameter

    from selfstab_ros.ros.recorder import RecorderNode
    from selfstab_ros.ros.supervisor_node import SupervisorNode

    def overrides(values: dict[str, Any]) -> list[Any]:
        return [Parameter(k, value=v) for k, v in values.items()]

    ctx = harness.context
    nodes: dict[str, Any] = {}
    if record:
        nodes['recorder'] = harness.add(RecorderNode(context=ctx, parameter_overrides=overrides(
            {'output': record, 'topics': list(STACK_TOPICS)})))
    waiting = 3 if record else 2
    nodes['base'] = harness.add(DiffDriveBaseNode(context=ctx, parameter_overrides=overrides(
        {'seed': seed, 'wait_for_subscribers': waiting, **(base or {})})))
    nodes['driver'] = harness.add(WaypointDriverNode(
        context=ctx, cli_args=['--ros-args', '-r', 'cmd_vel:=cmd_vel_policy'],
        parameter_overrides=overrides({'seed': seed})))
    nodes['supervisor'] = harness.add(SupervisorNode(
        context=ctx, cli_args=['--ros-args', '--params-file', params_file, '-r', 'state:=odom',
                               '-r', 'nominal_cmd:=cmd_vel_policy', '-r', 'cmd:=cmd_vel'],
        parameter_overrides=overrides(supervisor or {})))
    return nodes
