"""The sim bridge node: a PyBullet world behind the ``state`` / ``cmd`` topics.

``ros2 run selfstab_ros sim_bridge --ros-args -p world:=maze|lander ...``. The episode logic is
:class:`sim_bridge.session.Session`; this node adds parameters, lock-step pacing and the ROS
side: it publishes ``state`` (``Float64MultiArray``), ``/clock``
(sim time), ``perturbations`` and ``episodes`` (JSON ``String`` with ``seq``), subscribes to
``cmd`` (``Int32``), and offers ``~/perturb`` and ``~/reset`` (``Trigger``). See docs/sim.md.
Parameters are ``PARAMETERS`` (:mod:`selfstab_ros.ros.params`), QoS per topic included.
Constructing the node is cheap: :meth:`SimBridgeNode.configure` connects PyBullet and builds
the world, on the first spin (``autostart``) or when called (``main`` calls it first, so a bad
layout exits 2 with one line).

Pacing (docs/interfaces.md): with ``lockstep: true`` it publishes state k and steps only when
the command answering it arrives; commands published before state k (a supervisor's watchdog
stop, a duplicate) are discarded by their source timestamp, and state k is republished when no
command comes within ``cmd_timeout``. With ``lockstep: false`` it steps at ``rate_hz`` with the
latest command, or the stop command when none arrived since the last step.
"""
from __future__ import annotations

import time
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import Trigger

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.paramspec import read_qos
from selfstab_ros.ros.executors import Executable, run_node
from selfstab_ros.ros.params import declare_all, qos_profile, validator
from sim_bridge.bridge_params import (  # noqa: F401 -- re-exported: the node's parameters
    DEFAULTS,
    PARAMETERS,
    QOS_TOPICS,
    WORLDS,
    BridgeParams,
    demand_spec,
    make_session,
    make_world,
)
from sim_bridge.session import Session, SessionParams, Tick, to_json
from sim_bridge.start_gate import StartGate
from sim_bridge.worlds.bullet import direct_client


class SimBridgeNode(Node):
    """The sim bridge (see the module docstring)."""

    def __init__(self, node_name: str = 'sim_bridge', **kwargs: Any) -> None:
        """Declare parameters, create topics, services and the timer; connect nothing yet.

        The world (PyBullet) is built by :meth:`configure`: on the first spin with
        ``autostart``, else when called.

        Raises:
            ConfigError: a parameter is out of range or not one of its choices.

        """
        super().__init__(node_name, **kwargs)
        values = declare_all(self, PARAMETERS)
        self.params = p = BridgeParams.from_values(values)
        qos = {t: qos_profile(q) for t, q in read_qos(values, QOS_TOPICS).items()}
        rate, _ = DEFAULTS[p.world]
        self.rate_hz = p.rate_hz or rate
        self._client: Any = None
        self.world: Any = None
        self.session: Session | None = None
        self._state_pub = self.create_publisher(Float64MultiArray, 'state', qos['state'])
        self._pert_pub = self.create_publisher(String, 'perturbations', qos['perturbations'])
        self._episode_pub = self.create_publisher(String, 'episodes', qos['episodes'])
        self._clock_pub = (self.create_publisher(Clock, '/clock', qos['clock'])
                           if p.publish_clock else None)
        self.create_subscription(Int32, 'cmd', self._on_cmd, qos['cmd'])
        self.create_service(Trigger, '~/perturb', self._on_perturb)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(validator(PARAMETERS))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pert_seq = 0
        self._episode_seq = 0
        self._gate = StartGate(p.start_delay, p.start_on_cmd, p.lockstep)
        self.finished = False
        self._awaiting = False
        self._published_ns = 0
        self._published_mono = 0.0
        self._tick: Tick | None = None
        self._latest_cmd: int | None = None
        self.republished = 0
        self.discarded = 0
        self.steps = 0
        self._autostart = bool(values['autostart'])
        period = 0.05 if p.lockstep else 1.0 / self.rate_hz
        self._timer = self.create_timer(period, self._on_timer)

    def configure(self) -> SimBridgeNode:
        """Connect PyBullet and build the world and the session (once); return the node.

        Raises:
            ConfigError: the world cannot be built (an unknown layout, a bad file), one line.

        """
        if self.session is not None:
            return self
        p = self.params
        client = direct_client()
        try:
            world, regions = make_world(p, client)
        except SelfStabError:
            client.disconnect()
            raise
        self._client, self.world = client, world
        self.session = make_session(p, world, regions)
        self.get_logger().info(f'configured: {p.world}'
                               + (f' (layout {p.layout})' if p.world == 'maze' else ''))
        return self

    @property
    def configured(self) -> bool:
        """Whether the world is built (:meth:`configure` succeeded)."""
        return self.session is not None

    # --- parameters ------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Apply run-time changes (perturb_prob, max_episodes, demand_*, cmd_timeout, ...).

        rclpy has already checked types, ranges and read-only from the descriptors, and the
        spec's validator the choices.
        """
        current = {k: getattr(self.params, k) for k in BridgeParams.__dataclass_fields__}
        current.update({p.name: p.value for p in params if p.name in current})
        try:
            new = BridgeParams(**current)
        except SelfStabError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.params = new
        if self.session is not None:
            self.session.params = SessionParams(float(new.perturb_prob),
                                                self.session.params.max_steps,
                                                self.session.params.seed)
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
        if self.finished:
            return
        if self.session is None:
            if not self._autostart:
                return
            try:
                self.configure()
            except SelfStabError as exc:
                self.finished = True  # nothing to step: stay idle, say why once
                self.get_logger().error(f'cannot configure: {exc}')
                return
        if not self._gate.started:  # the first state: after a command, while they come
            if self._gate.on_timer(time.monotonic(), self._ready()):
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

    @property
    def started_on_cmd(self) -> bool:
        """Whether the first state followed a command (``start_on_cmd``; start_gate.py)."""
        return self._gate.started_on_cmd

    def _on_cmd(self, msg: Int32, info: Any) -> None:
        if self.session is None:
            return
        if not self._gate.started and self.params.lockstep:  # before the first state: stale
            self.discarded += 1
            if self._gate.on_cmd(time.monotonic()):
                self._publish(self.session.start())
            return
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
        return demand_spec(self.params)

    def _on_perturb(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.session is None:
            response.success, response.message = False, 'not configured'
            return response
        spec = self._demand_spec()
        self.session.request_perturbation(spec)
        response.success = True
        response.message = f'perturbation queued for the next step: {spec or "random"}'
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.session is None or not self._gate.started or self.finished:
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
            if self.world is not None:
                self.world.close()
            if self._client is not None:
                self._client.disconnect()
        except Exception:  # noqa: BLE001, S110 -- already disconnected
            pass
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the bridge until shutdown (``ros2 run selfstab_ros sim_bridge``).

    ``--help`` prints the parameters and exits 0 before rclpy starts; a bad ``-p`` rule,
    params file or layout exits 2 with one line (:func:`selfstab_ros.ros.executors.run_node`).
    """
    executable = Executable(
        'sim_bridge',
        'A simulated robot (the PyBullet maze or lander) behind the state and cmd topics: it '
        'publishes state, /clock, perturbations and episodes, steps on each cmd (lockstep) or '
        'at rate_hz, and offers ~/perturb and ~/reset. See docs/sim.md.', PARAMETERS)

    def configure_and_spin(node: SimBridgeNode) -> None:
        node.configure()  # a bad layout exits 2 with one line before any spinning
        rclpy.spin(node)

    run_node('sim_bridge', SimBridgeNode, args, configure_and_spin, executable)


if __name__ == '__main__':
    main()
