"""The sim bridge node: a PyBullet world behind the ``state`` / ``cmd`` topics.

``ros2 run selfstab_ros sim_bridge --ros-args -p world:=maze|lander ...``. The episode logic is
:class:`sim_bridge.session.Session`; this node adds parameters, lock-step pacing and the ROS
side: it publishes ``state`` (``Float64MultiArray``), ``/clock``
(sim time), ``perturbations`` and ``episodes`` (JSON ``String`` with ``seq``), subscribes to
``cmd`` (``Int32``), and offers ``~/perturb`` and ``~/reset`` (``Trigger``). See docs/sim.md.

Pacing (docs/interfaces.md): with ``lockstep: true`` it publishes state k and steps only when
the command answering it arrives; commands published before state k (a supervisor's watchdog
stop, a duplicate) are discarded by their source timestamp, and state k is republished when no
command comes within ``cmd_timeout``. With ``lockstep: false`` it steps at ``rate_hz`` with the
latest command, or the stop command when none arrived since the last step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import Trigger

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.ros.executors import run_node
from sim_bridge.session import (
    Session,
    SessionParams,
    Tick,
    grid_regions,
    lander_regions,
    to_json,
)
from sim_bridge.worlds.bullet import direct_client

WORLDS = ('maze', 'lander')
#: world -> (default rate_hz, default max_steps)
_DEFAULTS = {'maze': (10.0, 200), 'lander': (50.0, 1000)}

_PARAMS: tuple[tuple[str, Any, str, dict[str, Any]], ...] = (
    ('world', 'maze', 'maze (the grid robot) or lander', {'read_only': True}),
    ('layout', 'open', 'maze layout name (config/maze_<name>.txt) or path', {'read_only': True}),
    ('lockstep', True, 'step when the command answering the last state arrives (else at '
     'rate_hz)', {'read_only': True}),
    ('rate_hz', 0.0, 'fixed stepping rate; 0: the world default (maze 10, lander 50)',
     {'low': 0.0, 'high': 1000.0, 'read_only': True}),
    ('perturb_prob', 0.05, 'probability of a random perturbation after each step',
     {'low': 0.0, 'high': 1.0}),
    ('perturb_kind', 'impulse', 'maze: impulse (slides, walls stop it) or displacement',
     {'read_only': True}),
    ('perturb_max', 6, 'maze: a perturbation pushes 1..perturb_max cells',
     {'int_low': 1, 'int_high': 100, 'read_only': True}),
    ('max_steps', 0, 'episode step limit (outcome timeout); 0: the world default (maze 200, '
     'lander 1000)', {'int_low': 0, 'int_high': 10**9, 'read_only': True}),
    ('max_episodes', 0, 'stop stepping after this many episodes; 0: never',
     {'int_low': 0, 'int_high': 10**9}),
    ('seed', 0, 'seeds start states, physics noise and perturbations',
     {'int_low': 0, 'int_high': 2**31 - 1, 'read_only': True}),
    ('safe_x', 0.4, 'lander: lambda of the safety constraint |x| <= lambda, for extents and '
     'recoveries', {'low': 1e-6, 'high': 0.999999, 'read_only': True}),
    ('cmd_timeout', 5.0, 'lockstep: republish the state when no command came for this long (s)',
     {'low': 0.01, 'high': 3600.0}),
    ('wait_for_subscribers', 1, 'publish the first state once state has this many subscribers '
     'and cmd a publisher', {'int_low': 0, 'int_high': 100, 'read_only': True}),
    ('start_delay', 0.5, 'then wait this long (s) more, so every node has matched every topic',
     {'low': 0.0, 'high': 60.0, 'read_only': True}),
    ('perturb_at_step', 0, 'also perturb every episode after this step, as the demand_* '
     'parameters say; 0: never', {'int_low': 0, 'int_high': 10**9}),
    ('demand_direction', -1, 'maze ~/perturb: direction N S E W = 0..3; -1 random',
     {'int_low': -1, 'int_high': 3}),
    ('demand_cells', 0, 'maze ~/perturb: cells to push; 0 random', {'int_low': 0,
                                                                    'int_high': 1000}),
    ('demand_impulse', 0.0, 'lander ~/perturb: lateral impulse (N s, signed); 0 random',
     {'low': -1000.0, 'high': 1000.0}),
    ('publish_clock', True, 'publish /clock (sim time)', {'read_only': True}),
)


@dataclass(frozen=True)
class BridgeParams:
    """The bridge's parameters, typed (see ``_PARAMS`` for their meaning)."""

    world: str
    layout: str
    lockstep: bool
    rate_hz: float
    perturb_prob: float
    perturb_kind: str
    perturb_max: int
    max_steps: int
    max_episodes: int
    seed: int
    safe_x: float
    cmd_timeout: float
    wait_for_subscribers: int
    start_delay: float
    perturb_at_step: int
    demand_direction: int
    demand_cells: int
    demand_impulse: float
    publish_clock: bool

    def __post_init__(self) -> None:
        if self.world not in WORLDS:
            raise ConfigError(f'world must be one of {WORLDS}, got {self.world!r}')


def _descriptor(name: str, text: str, opts: dict[str, Any]) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=text, read_only=opts.get('read_only', False))
    if 'low' in opts:
        d.floating_point_range = [FloatingPointRange(from_value=float(opts['low']),
                                                     to_value=float(opts['high']))]
    if 'int_low' in opts:
        d.integer_range = [IntegerRange(from_value=int(opts['int_low']),
                                        to_value=int(opts['int_high']))]
    return d


def make_world(params: BridgeParams, client: Any) -> tuple[Any, Any]:
    """Build the world and its safety regions from the parameters."""
    if params.world == 'maze':
        from selfstab_ros.worlds import maze
        from sim_bridge.worlds.pybullet_grid import GridParams, PyBulletGrid

        layout = maze.load_layout(params.layout)
        world: Any = PyBulletGrid(client, layout, GridParams(
            perturb_kind=params.perturb_kind, perturb_max=params.perturb_max))
        return world, grid_regions(layout.rows, layout.cols, layout.safe_low, layout.safe_high)
    from sim_bridge.worlds.pybullet_lander import PyBulletLander

    return PyBulletLander(client), lander_regions(params.safe_x)


class SimBridgeNode(Node):
    """The sim bridge (see the module docstring)."""

    def __init__(self, node_name: str = 'sim_bridge', **kwargs: Any) -> None:
        """Declare parameters, build the world, create topics, services and the timer."""
        super().__init__(node_name, **kwargs)
        for name, default, text, opts in _PARAMS:
            self.declare_parameter(name, default, _descriptor(name, text, opts))
        values = {name: self.get_parameter(name).value for name, *_ in _PARAMS}
        self.params = p = BridgeParams(**values)
        rate, steps = _DEFAULTS[p.world]
        self.rate_hz = p.rate_hz or rate
        self._client = direct_client()
        self.world, regions = make_world(p, self._client)
        self.session = Session(self.world, regions, SessionParams(
            p.perturb_prob, p.max_steps or steps, p.seed))
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                              reliability=ReliabilityPolicy.RELIABLE)
        reports = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(Float64MultiArray, 'state', reliable)
        self._pert_pub = self.create_publisher(String, 'perturbations', reports)
        self._episode_pub = self.create_publisher(String, 'episodes', reports)
        self._clock_pub = (self.create_publisher(Clock, '/clock', 10) if p.publish_clock
                           else None)
        self.create_subscription(Int32, 'cmd', self._on_cmd, reliable)
        self.create_service(Trigger, '~/perturb', self._on_perturb)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.session.schedule(p.perturb_at_step, self._demand_spec())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pert_seq = 0
        self._episode_seq = 0
        self._started = False
        self._ready_since: float | None = None
        self.finished = False
        self._awaiting = False
        self._published_ns = 0
        self._published_mono = 0.0
        self._tick: Tick | None = None
        self._latest_cmd: int | None = None
        self.republished = 0
        self.discarded = 0
        self.steps = 0
        period = 0.05 if p.lockstep else 1.0 / self.rate_hz
        self._timer = self.create_timer(period, self._on_timer)

    # --- parameters ------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Apply run-time changes (perturb_prob, max_episodes, demand_*, cmd_timeout, ...).

        rclpy has already checked types, ranges and read-only from the descriptors.
        """
        current = {k: getattr(self.params, k) for k in BridgeParams.__dataclass_fields__}
        current.update({p.name: p.value for p in params if p.name in current})
        try:
            new = BridgeParams(**current)
            session = SessionParams(float(new.perturb_prob), self.session.params.max_steps,
                                    self.session.params.seed)
        except SelfStabError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.params = new
        self.session.params = session
        self.session.schedule(new.perturb_at_step, self._demand_spec())
        return SetParametersResult(successful=True)

    # --- publishing ------------------------------------------------------------------------

    def _publish(self, tick: Tick) -> None:
        stamp = self.world.sim_time
        if self._clock_pub is not None:
            msg = Clock()
            msg.clock.sec = int(stamp)
            msg.clock.nanosec = int(round((stamp - int(stamp)) * 1e9)) % 1_000_000_000
            self._clock_pub.publish(msg)
        if tick.episode_result is not None:
            result = tick.episode_result
            self._episode_pub.publish(String(data=to_json(result, self._episode_seq, stamp)))
            self._episode_seq += 1
            self.get_logger().info(
                f"episode {result['episode']}: {result['outcome']} after {result['steps']} "
                f"steps, score {result['score']:.1f}, {result['perturbations']} perturbations, "
                f"{result['recoveries']} recoveries")
            if self.params.max_episodes and self.session.episodes_done >= self.params.max_episodes:
                self.finished = True
                self._awaiting = False
                self.get_logger().info(f'{self.session.episodes_done} episodes done; idle')
                return
        if tick.perturbation is not None:
            self._pert_pub.publish(String(data=to_json(tick.perturbation, self._pert_seq,
                                                       stamp)))
            self._pert_seq += 1
        self._tick = tick
        self._published_ns = time.time_ns()
        self._published_mono = time.monotonic()
        self._state_pub.publish(Float64MultiArray(data=[float(v) for v in tick.state]))
        self._awaiting = self.params.lockstep

    def _ready(self) -> bool:
        n = self.params.wait_for_subscribers
        return n == 0 or (self.count_subscribers('state') >= n
                          and self.count_publishers('cmd') >= 1)

    def _step(self, cmd: int) -> None:
        try:
            tick = self.session.command(cmd)
        except SelfStabError as exc:
            self.get_logger().error(f'simulation failed, resetting the episode: {exc}')
            tick = self.session.start()
        self.steps += 1
        self._publish(tick)

    # --- callbacks -------------------------------------------------------------------------

    def _on_timer(self) -> None:
        p = self.params
        if self.finished:
            return
        if not self._started:
            now = time.monotonic()
            if self._ready_since is None and self._ready():
                self._ready_since = now
            if self._ready_since is not None and now - self._ready_since >= p.start_delay:
                self._started = True
                self._publish(self.session.start())
            return
        if self.params.lockstep:
            waited = time.monotonic() - self._published_mono
            if self._awaiting and waited > self.params.cmd_timeout:
                if self._tick is None:  # set when started
                    raise RuntimeError('self._tick is unset: set when started')
                self.republished += 1
                self.get_logger().warning(
                    f'no cmd for {self.params.cmd_timeout:.2f} s: republishing the state',
                    throttle_duration_sec=5.0)
                tick = self._tick
                self._publish(Tick(tick.state, tick.episode, tick.step, terminal=tick.terminal))
            return
        cmd = self._latest_cmd if self._latest_cmd is not None else self.world.stop_action
        self._latest_cmd = None
        self._step(cmd)

    def _on_cmd(self, msg: Int32, info: Any) -> None:
        if not self.params.lockstep:
            self._latest_cmd = int(msg.data)
            return
        source = info.get('source_timestamp', 0) if isinstance(info, dict) else 0
        if not self._awaiting or (source and source < self._published_ns):
            self.discarded += 1
            return
        self._awaiting = False
        self._step(int(msg.data))

    def _demand_spec(self) -> dict[str, Any]:
        p = self.params
        spec: dict[str, Any] = {}
        if p.world == 'maze':
            if p.demand_direction >= 0:
                spec['direction'] = p.demand_direction
            if p.demand_cells > 0:
                spec['cells'] = p.demand_cells
        elif p.demand_impulse:
            spec = {'kind': 'shove', 'impulse': p.demand_impulse}
        return spec

    def _on_perturb(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        spec = self._demand_spec()
        self.session.request_perturbation(spec)
        response.success = True
        response.message = f'perturbation queued for the next step: {spec or "random"}'
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if not self._started or self.finished:
            response.success = False
            response.message = 'not running'
            return response
        tick = self.session.abort_episode()
        self._publish(tick)
        response.success = True
        response.message = f'episode {tick.episode} started'
        return response

    def destroy_node(self) -> None:
        """Release the world and the physics client, then the node."""
        try:
            self.world.close()
            self._client.disconnect()
        except Exception:  # noqa: BLE001, S110 -- already disconnected
            pass
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the bridge until shutdown (``ros2 run selfstab_ros sim_bridge``)."""
    run_node('sim_bridge', SimBridgeNode, args)


if __name__ == '__main__':
    main()
