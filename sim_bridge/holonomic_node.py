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
docs/onboarding.md puts the supervisor between the two.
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
from selfstab_ros.testing.drives import DIRECTIONS, Wanderer
from selfstab_ros.worlds.holonomic import HolonomicParams, HolonomicWorld
from sim_bridge.start_gate import StartGate

_BIG = 10**9
#: The base's topics with configurable QoS (``qos.<topic>.*``).
BASE_QOS = {'odom': QosDefault(10), 'cmd_vel': QosDefault(10),
            'perturbations': QosDefault(100), 'episodes': QosDefault(100)}
BASE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('lockstep', True, 'step when the command answering the last odometry arrives',
              True),
    ParamSpec('rate_hz', 10.0, 'stepping rate without lockstep', True, 0.1, 1000.0),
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
    ParamSpec('max_steps', 0, 'stop stepping after this many steps (the last odometry stays '
              'published); 0: never', True, 0, _BIG),
    ParamSpec('wait_for_subscribers', 1, 'start once odom has this many subscribers and '
              'cmd_vel a publisher', True, 0, 100),
    ParamSpec('start_delay', 0.3, 'then wait this long (s) so every node matched every topic',
              True, 0.0, 60.0),
    ParamSpec('start_on_cmd', 1.0, 'lockstep: when commands already come before the first '
              'odometry (a supervisor stopping the robot until it has a state), publish it '
              'right after one, waiting at most this long (s); 0: on the timer', True, 0.0,
              60.0),
    *qos_specs(BASE_QOS),
)
#: The driver's topics with configurable QoS.
WANDER_QOS = {'odom': QosDefault(10), 'cmd_vel': QosDefault(10)}
WANDER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('seed', 0, 'seeds the waypoints', True, 0, 2**31 - 1),
    ParamSpec('cruise', 0.5, 'driving speed (m/s)', True, 0.0, 100.0),
    ParamSpec('area', 0.8, 'waypoints are drawn in |x|, |y| <= area', True, 0.0, 1e6),
    ParamSpec('reach', 0.1, 'a waypoint this close counts as reached', True, 1e-6, 1e6),
    *qos_specs(WANDER_QOS),
)


class HolonomicBridgeNode(Node):
    """The simulated base (see the module docstring)."""

    def __init__(self, node_name: str = 'holonomic_base', **kwargs: Any) -> None:
        """Declare parameters, build the world, create topics, the service and the timer."""
        super().__init__(node_name, **kwargs)
        p = declare_all(self, BASE_PARAMETERS)
        qos = {t: qos_profile(q) for t, q in read_qos(p, BASE_QOS).items()}
        self.p = p
        self.world = HolonomicWorld(HolonomicParams(
            dt=float(p['dt']), shove_speed=(float(p['shove_low']), float(p['shove_high']))))
        self.world.reset(seed=int(p['seed']))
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
        self._cmd = np.zeros(2)
        self._cmd_mono = -math.inf
        period = 0.01 if p['lockstep'] else 1.0 / float(p['rate_hz'])
        self._timer = self.create_timer(period, self._on_timer)

    def _publish(self) -> None:
        s = self.world.state
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(s[0]), float(s[1])
        msg.pose.pose.orientation.w = 1.0
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(s[2]), float(s[3])
        self._published_ns = time.time_ns()
        self._published_mono = time.monotonic()
        self._odom_pub.publish(msg)
        self._awaiting = bool(self.p['lockstep'])

    def _report(self, pub: Any, body: dict[str, Any], seq: int) -> None:
        body = {'seq': seq, 'stamp': self.get_clock().now().nanoseconds / 1e9, **body}
        pub.publish(String(data=json.dumps(body)))

    def _step(self, cmd: np.ndarray) -> None:
        state = self.world.step(cmd)
        self.steps += 1
        every = int(self.p['shove_every'])
        if self._shove_requested or (every and self.steps % every == 0):
            self._shove_requested = False
            kick = self.world.shove()
            self._report(self._pert_pub, {'step': self.steps, 'episode': self.episode,
                                          'delta_v': [float(v) for v in kick],
                                          'state': [float(v) for v in self.world.state]},
                         self.shoves)
            self.shoves += 1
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
        if not self._gate.started:  # the first odometry: after a command, while they come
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
        silent = time.monotonic() - self._cmd_mono > float(self.p['cmd_timeout'])
        self._step(np.zeros(2) if silent else self._cmd)

    def _on_cmd(self, msg: Twist, info: Any) -> None:
        if self.finished:
            return
        cmd = np.array([msg.linear.x, msg.linear.y], dtype=np.float64)
        if not np.all(np.isfinite(cmd)):
            self.get_logger().warning(f'ignoring a non-finite cmd_vel {cmd.tolist()}',
                                      throttle_duration_sec=1.0)
            return
        if not self.p['lockstep']:
            self._cmd, self._cmd_mono = cmd, time.monotonic()
            return
        if not self._gate.started:  # before the first odometry: it answers nothing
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


class WanderNode(Node):
    """Drives E/W/N/S towards seeded random waypoints inside the safe square (the policy)."""

    def __init__(self, node_name: str = 'wander', **kwargs: Any) -> None:
        """Declare parameters and create the odometry subscription and the command publisher."""
        super().__init__(node_name, **kwargs)
        p = declare_all(self, WANDER_PARAMETERS)
        qos = {t: qos_profile(q) for t, q in read_qos(p, WANDER_QOS).items()}
        self.p = p
        self.wanderer = Wanderer(int(p['seed']), float(p['area']), float(p['reach']))
        self._pub = self.create_publisher(Twist, 'cmd_vel', qos['cmd_vel'])
        self.create_subscription(Odometry, 'odom', self._on_odom, qos['odom'])
        self.commands = 0

    def _on_odom(self, msg: Odometry) -> None:
        pos = msg.pose.pose.position
        vx, vy = DIRECTIONS[self.wanderer.choose(pos.x, pos.y)]
        out = Twist()
        out.linear.x, out.linear.y = vx * self.p['cruise'], vy * self.p['cruise']
        self._pub.publish(out)
        self.commands += 1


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


if __name__ == '__main__':
    main()


def run_until_finished(harness: Any, base: HolonomicBridgeNode, *, drain: float = 0.5,
                       timeout: float = 120.0) -> None:
    """Spin until ``base`` did its ``max_steps``, then ``drain`` seconds more.

    Every node then has taken every message of the run (the last odometry, its command), so a
    recording and the nodes' own counts describe the same run.
    """
    harness.spin_until(lambda: base.finished, timeout=timeout, what='the run to finish')
    end = time.monotonic() + drain
    harness.spin_until(lambda: time.monotonic() > end, timeout=drain + 5.0, what='draining')


#: the topics the example records
STACK_TOPICS = ('odom', 'cmd_vel_policy', 'cmd_vel', 'supervisor_events', 'perturbations',
                'episodes', 'supervisor/config')


def holonomic_stack(harness: Any, params_file: str, *, base: dict[str, Any] | None = None,
                    supervisor: dict[str, Any] | None = None, record: str | None = None,
                    seed: int = 0) -> dict[str, Any]:
    """Compose the example's stack on a harness executor (in-process, one context).

    base -> ``odom`` -> wander -> ``cmd_vel_policy`` -> supervisor (``--params-file``,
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
    nodes['base'] = harness.add(HolonomicBridgeNode(context=ctx, parameter_overrides=overrides(
        {'seed': seed, 'wait_for_subscribers': waiting, **(base or {})})))
    nodes['wander'] = harness.add(WanderNode(
        context=ctx, cli_args=['--ros-args', '-r', 'cmd_vel:=cmd_vel_policy'],
        parameter_overrides=overrides({'seed': seed})))
    nodes['supervisor'] = harness.add(SupervisorNode(
        context=ctx, cli_args=['--ros-args', '--params-file', params_file, '-r', 'state:=odom',
                               '-r', 'nominal_cmd:=cmd_vel_policy', '-r', 'cmd:=cmd_vel'],
        parameter_overrides=overrides(supervisor or {})))
    return nodes
