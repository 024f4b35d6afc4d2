"""The simulated mobile bases' shared shell: base node, driver node, the example stack, its runs.

``BaseNode`` is what every simulated base does on ROS: ``odom`` out, ``cmd_vel`` in, the start
gate, lock step or a timer, shoves every ``shove_every`` steps or on ``~/shove`` (reported on
``perturbations``), episodes ended by leaving the yard (reported on ``episodes``). A robot's
module (``holonomic_node.py``, ``diffdrive_node.py``) adds only what is its own: its world, how
odometry and ``cmd_vel`` carry its state and command, what a shove does, which command steps
the world when no fresh one came, its parameter table. ``DriverNode`` likewise leaves a driver
only its policy. ``mobile_base_stack`` composes a base, a driver, the supervisor and a recorder
on one harness executor; ``run_until_finished`` spins it through a run.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any, ClassVar, Protocol

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from selfstab_ros.paramspec import ParamSpec, QosDefault, read_qos
from selfstab_ros.ros.params import declare_all, qos_profile
from sim_bridge.start_gate import StartGate

#: A base's topics with configurable QoS (``qos.<topic>.*``).
BASE_QOS = {'odom': QosDefault(10), 'cmd_vel': QosDefault(10),
            'perturbations': QosDefault(100), 'episodes': QosDefault(100)}
#: A driver's topics with configurable QoS.
DRIVER_QOS = {'odom': QosDefault(10), 'cmd_vel': QosDefault(10)}
_BIG = 10**9
#: The first rows of every base's parameter table: how it steps.
STEPPING_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('lockstep', True, 'step when the command answering the last odometry arrives',
              True),
    ParamSpec('rate_hz', 10.0, 'stepping rate without lockstep', True, 0.1, 1000.0),
)
#: The rows after the robot's own: when a base stops and when it starts.
RUN_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('max_steps', 0, 'stop stepping after this many steps (the last odometry stays '
              'published); 0: never', True, 0, _BIG),
    ParamSpec('wait_for_subscribers', 1, 'start once odom has this many subscribers and '
              'cmd_vel a publisher', True, 0, 100),
    ParamSpec('start_delay', 0.3, 'then wait this long (s) so every node matched every topic',
              True, 0.0, 60.0),
)
#: the topics the examples record; the supervisor's latched config lets ``selfstab whatif``
#: run a log without a params file
STACK_TOPICS = ('odom', 'cmd_vel_policy', 'cmd_vel', 'supervisor_events', 'perturbations',
                'episodes', 'supervisor/config')


class SimulatedWorld(Protocol):
    """What a base node needs of its pure world."""

    @property
    def state(self) -> np.ndarray:
        """The current state; its first two entries are the position x, y."""

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode (seeding the start poses when ``seed`` is given)."""

    def step(self, cmd: Any) -> np.ndarray:
        """Advance one control period under ``cmd``; return the new state."""


def _floats(values: Any) -> list[float]:
    return [float(v) for v in values]


class BaseNode(Node):
    """A simulated base on Odometry + Twist (see the module docstring).

    A subclass sets ``PARAMETERS`` (which must hold ``STEPPING_PARAMETERS``,
    ``RUN_PARAMETERS``, ``dt``, ``cmd_timeout``, ``seed``, ``shove_every``, ``yard`` and
    ``start_on_cmd``, QoS of ``BASE_QOS``) and the hooks below.
    """

    PARAMETERS: ClassVar[tuple[ParamSpec, ...]]

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        """Declare parameters, build the world, create topics, the service and the timer."""
        super().__init__(node_name, **kwargs)
        p = declare_all(self, self.PARAMETERS)
        qos = {t: qos_profile(q) for t, q in read_qos(p, BASE_QOS).items()}
        self.p = p
        self.world = self._make_world(p)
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
        period = 0.01 if p['lockstep'] else 1.0 / float(p['rate_hz'])
        self._timer = self.create_timer(period, self._on_timer)

    # -- what each robot says for itself
    def _make_world(self, p: dict[str, Any]) -> SimulatedWorld:
        """The pure world, from the declared parameters."""
        raise NotImplementedError

    def _fill_odometry(self, msg: Odometry, state: np.ndarray) -> None:
        """Write ``state`` into the odometry's pose and twist."""
        raise NotImplementedError

    def _command_of(self, msg: Twist) -> np.ndarray:
        """The world's command a ``cmd_vel`` message carries."""
        raise NotImplementedError

    def _hold(self, cmd: np.ndarray) -> None:
        """Without lockstep: keep a fresh command for the next timer step."""
        raise NotImplementedError

    def _timed_command(self) -> np.ndarray | None:
        """Without lockstep: the command the timer steps the world with."""
        raise NotImplementedError

    def _shove(self, state: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        """Shove the world; return the report's own fields and the state the yard judges."""
        raise NotImplementedError

    # -- the shared shell
    def _publish(self) -> None:
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        self._fill_odometry(msg, self.world.state)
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
            fields, state = self._shove(state)
            self._report(self._pert_pub, {'step': self.steps, 'episode': self.episode,
                                          **fields}, self.shoves)
            self.shoves += 1
        if np.any(np.abs(state[:2]) > float(self.p['yard'])):
            self._report(self._episode_pub, {'episode': self.episode, 'outcome': 'left the '
                                             'yard', 'steps': self.steps,
                                             'state': _floats(state)}, self._episode_seq)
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
        self._step(self._timed_command())

    def _on_cmd(self, msg: Twist, info: Any) -> None:
        if self.finished:
            return
        cmd = self._command_of(msg)
        if not np.all(np.isfinite(cmd)):
            self.get_logger().warning(f'ignoring a non-finite cmd_vel {cmd.tolist()}',
                                      throttle_duration_sec=1.0)
            return
        if not self.p['lockstep']:
            self._hold(cmd)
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


class DriverNode(Node):
    """A policy's stand-in: on each odometry, one ``cmd_vel`` from the subclass's ``_drive``."""

    PARAMETERS: ClassVar[tuple[ParamSpec, ...]]

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        """Declare parameters and create the odometry subscription and the command publisher."""
        super().__init__(node_name, **kwargs)
        p = declare_all(self, self.PARAMETERS)
        qos = {t: qos_profile(q) for t, q in read_qos(p, DRIVER_QOS).items()}
        self.p = p
        self._pub = self.create_publisher(Twist, 'cmd_vel', qos['cmd_vel'])
        self.create_subscription(Odometry, 'odom', self._on_odom, qos['odom'])
        self.commands = 0

    def _drive(self, msg: Odometry, out: Twist) -> None:
        """Write the policy's command for the odometry ``msg`` into ``out``."""
        raise NotImplementedError

    def _on_odom(self, msg: Odometry) -> None:
        out = Twist()
        self._drive(msg, out)
        self._pub.publish(out)
        self.commands += 1


def mobile_base_stack(harness: Any, params_file: str, base_node: Callable[..., BaseNode],
                      driver_node: Callable[..., DriverNode], driver_role: str, *,
                      base: dict[str, Any] | None = None,
                      supervisor: dict[str, Any] | None = None, record: str | None = None,
                      seed: int = 0) -> dict[str, Any]:
    """Compose an example's stack on a harness executor (in-process, one context).

    base -> ``odom`` -> driver -> ``cmd_vel_policy`` -> supervisor (``--params-file``,
    remapped ``state:=odom nominal_cmd:=cmd_vel_policy cmd:=cmd_vel``) -> ``cmd_vel`` -> base;
    a recorder writes ``STACK_TOPICS`` to ``record`` when given. ``base`` and ``supervisor``
    are parameter overrides. Returns the nodes by role (``recorder``, ``base``,
    ``driver_role``, ``supervisor``).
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
    nodes['base'] = harness.add(base_node(context=ctx, parameter_overrides=overrides(
        {'seed': seed, 'wait_for_subscribers': waiting, **(base or {})})))
    nodes[driver_role] = harness.add(driver_node(
        context=ctx, cli_args=['--ros-args', '-r', 'cmd_vel:=cmd_vel_policy'],
        parameter_overrides=overrides({'seed': seed})))
    nodes['supervisor'] = harness.add(SupervisorNode(
        context=ctx, cli_args=['--ros-args', '--params-file', params_file, '-r', 'state:=odom',
                               '-r', 'nominal_cmd:=cmd_vel_policy', '-r', 'cmd:=cmd_vel'],
        parameter_overrides=overrides(supervisor or {})))
    return nodes


def run_until_finished(harness: Any, base: BaseNode, *, drain: float = 0.5,
                       timeout: float = 120.0) -> None:
    """Spin until ``base`` did its ``max_steps``, then ``drain`` seconds more.

    Every node then has taken every message of the run (the last odometry, its command), so a
    recording and the nodes' own counts describe the same run.
    """
    harness.spin_until(lambda: base.finished, timeout=timeout, what='the run to finish')
    end = time.monotonic() + drain
    harness.spin_until(lambda: time.monotonic() > end, timeout=drain + 5.0, what='draining')
