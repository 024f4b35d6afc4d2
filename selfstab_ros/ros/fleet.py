"""The fleet host: many supervised robots in one process, on one executor.

``ros2 run selfstab_ros fleet --ros-args --params-file config/fleet_grid.yaml`` starts one
:class:`SupervisorNode` per entry of the ``fleet`` node's ``robots`` parameter, each named
``supervisor`` in its own namespace (``r0`` -> ``/r0/supervisor``), so each robot has exactly
the topics, services, diagnostics and events a single supervisor process has. Their parameters
come from the same file as ROS applies it to any node: ``/**`` for every robot, then the
robot's own ``/<namespace>/supervisor`` section. Robots that name the same model file share one
loaded copy while they only read it; a robot that learns (``learning: true``, or ``~/learn``
later) gets a copy of its own. Every robot's watchdog and diagnostics timers run on one
shared timer per period (:class:`SharedTimers`); the robots' diagnostics of one period go out
as one ``/diagnostics`` array of every robot's status (``fleet_diagnostics: batched``, the
default), and the heap built at start is frozen out of the garbage collector's full passes.
See docs/fleet.md (layout, executor choice, deployment).
"""
from __future__ import annotations

import gc
import os
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.paramspec import ParamSpec, QosParams
from selfstab_ros.ros.executors import (
    Executable,
    make_executor,
    run_node,
    shut_down,
    spin,
)
from selfstab_ros.ros.params import qos_profile
from selfstab_ros.ros.supervisor_node import SupervisorNode
from selfstab_ros.supervisor import cdr
from selfstab_ros.supervisor import params as supervisor_params

__all__ = ['DIAGNOSTICS', 'EXECUTORS', 'Fleet', 'SharedModels', 'SharedTimer', 'SharedTimers',
           'main', 'robot_namespaces']

#: the fleet's executors; the default is the first (the evidence is in docs/fleet.md)
EXECUTORS = ('events', 'single_threaded')
#: how the robots' /diagnostics go out: one array per period of every robot's status (the
#: default), or each robot's own message as a single supervisor sends it
DIAGNOSTICS = ('batched', 'per_robot')


class SharedModels:
    """Loads each model file once for the robots that only read it (a ``ModelLoader``)."""

    def __init__(self) -> None:
        """Start with no model loaded."""
        self._shared: dict[str, SafetyModel] = {}
        self.loads = 0

    def __call__(self, path: str, *, private: bool = False) -> SafetyModel:
        """Return the shared model of ``path``, or a fresh copy when ``private`` (learning)."""
        if private:
            self.loads += 1
            return SafetyModel.load(path)
        key = os.path.realpath(path)
        model = self._shared.get(key)
        if model is None:
            self.loads += 1
            model = self._shared[key] = SafetyModel.load(path)
        return model

    @property
    def files(self) -> int:
        """How many distinct files are shared."""
        return len(self._shared)


class SharedTimer:
    """One robot's periodic callback on the fleet's shared timer of its period.

    It offers what a supervisor uses of an rclpy ``Timer``: ``timer_period_ns`` (settable: a
    new period moves it to that period's timer) and ``cancel``.
    """

    __slots__ = ('_timers', '_period_ns', 'callback', 'robot', 'diagnostics')

    def __init__(self, timers: SharedTimers, period_ns: int, callback: Callable[[], Any],
                 robot: Any, diagnostics: QosParams | None = None) -> None:
        """Register ``callback`` of ``robot`` every ``period_ns`` (:meth:`SharedTimers.create`).

        With ``diagnostics`` (the robot's /diagnostics QoS) the callback returns the robot's
        status (``cdr.DiagnosticFields``), which goes out in the period's one array of that QoS.
        """
        self._timers = timers
        self._period_ns = period_ns
        self.callback = callback
        self.robot = robot
        self.diagnostics = diagnostics
        timers._join(self)

    @property
    def timer_period_ns(self) -> int:
        """The period in nanoseconds."""
        return self._period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, period_ns: int) -> None:
        self._timers._leave(self)
        self._period_ns = int(period_ns)
        self._timers._join(self)

    def cancel(self) -> None:
        """Stop calling the callback."""
        self._timers._leave(self)


class SharedTimers:
    """One rclpy timer of the fleet node per distinct period, calling every robot's in turn.

    A hundred robots' 50 Hz watchdogs are one timer callback per period instead of a hundred
    executor dispatches. A callback that raises is that robot's error: it is reported on that
    robot, which publishes its stop command, and the other robots' callbacks still run.
    With ``batch_diagnostics`` the robots' diagnostics of a period are one ``/diagnostics``
    message of all their statuses (one per distinct QoS), published by ``node``; a robot whose
    status raises is reported and left out of that message only, as its own timer would.
    """

    def __init__(self, node: Node, *, batch_diagnostics: bool = True) -> None:
        """Create the timers on ``node`` (the fleet node), as periods are asked for."""
        self.node = node
        self.batch_diagnostics = batch_diagnostics
        self._groups: dict[int, tuple[Any, list[SharedTimer]]] = {}
        self._diagnostics_pubs: dict[QosParams, Any] = {}
        # the statuses' CDR, each reused while it repeats (most robots' do between periods)
        self._diagnostics_writer = cdr.DiagnosticArrayWriter()
        #: /diagnostics arrays published and statuses carried (batched diagnostics only)
        self.diagnostics_published = self.statuses_published = 0

    def create(self, period_s: float, callback: Callable[[], Any],
               robot: Any) -> SharedTimer:
        """Call ``callback`` every ``period_s`` seconds on the shared timer of that period."""
        return SharedTimer(self, int(round(period_s * 1e9)), callback, robot)

    def create_diagnostics(self, period_s: float, status: Callable[[], Any], robot: Any,
                           qos: QosParams) -> SharedTimer:
        """Put ``status()`` in the period's /diagnostics array.

        ``status()`` returns the robot's :data:`~selfstab_ros.supervisor.cdr.DiagnosticFields`.
        """
        if qos not in self._diagnostics_pubs:  # at start, so it is matched by the first array
            self._diagnostics_pubs[qos] = self.node.create_publisher(
                DiagnosticArray, '/diagnostics', qos_profile(qos))
        return SharedTimer(self, int(round(period_s * 1e9)), status, robot, diagnostics=qos)

    def for_robot(self, robot: Any) -> Callable[[float, Callable[[], Any]], SharedTimer]:
        """Return ``create`` bound to ``robot``, shaped like ``Node.create_timer``."""
        return lambda period_s, callback: self.create(period_s, callback, robot)

    @property
    def periods(self) -> dict[float, int]:
        """Per period in seconds, how many callbacks its timer runs."""
        return {ns / 1e9: len(members) for ns, (_, members) in sorted(self._groups.items())}

    def remove_robot(self, robot: Any) -> None:
        """Drop every callback of ``robot`` (before it is destroyed)."""
        for _, members in list(self._groups.values()):
            for member in [m for m in members if m.robot is robot]:
                self._leave(member)

    def _join(self, member: SharedTimer) -> None:
        group = self._groups.get(member.timer_period_ns)
        if group is None:
            period_ns = member.timer_period_ns
            timer = self.node.create_timer(period_ns / 1e9, lambda: self._fire(period_ns))
            group = self._groups[period_ns] = (timer, [])
        group[1].append(member)

    def _leave(self, member: SharedTimer) -> None:
        group = self._groups.get(member.timer_period_ns)
        if group is None or member not in group[1]:
            return
        group[1].remove(member)
        if not group[1]:
            self.node.destroy_timer(group[0])
            del self._groups[member.timer_period_ns]

    def _fire(self, period_ns: int) -> None:
        group = self._groups.get(period_ns)
        if group is None:
            return
        batches: dict[QosParams, list[Any]] = {}
        for member in tuple(group[1]):
            try:
                out = member.callback()
                if member.diagnostics is not None:
                    batches.setdefault(member.diagnostics, []).append(out)
            except Exception as exc:  # noqa: BLE001 -- one robot's bug must not stop the rest
                try:
                    if member.diagnostics is not None:  # as a robot's own diagnostics timer
                        member.robot.report_error('diagnostics', exc)
                        continue
                    member.robot.report_error('timer', exc)
                    member.robot.publish_stop()
                except Exception:  # noqa: BLE001, S110 -- the context is going down
                    pass
        for qos, statuses in batches.items():
            self._publish_diagnostics(qos, statuses)

    def _publish_diagnostics(self, qos: QosParams, statuses: list[Any]) -> None:
        try:
            sec, nanosec = self.node.get_clock().now().seconds_nanoseconds()
            self._diagnostics_pubs[qos].publish(
                self._diagnostics_writer.write(sec, nanosec, '', statuses))
            self.diagnostics_published += 1
            self.statuses_published += len(statuses)
        except Exception as exc:  # noqa: BLE001 -- diagnostics must not take the fleet down
            self.node.get_logger().error(f'fleet diagnostics: {exc!r}',
                                         throttle_duration_sec=1.0)


def robot_namespaces(names: Sequence[str]) -> list[str]:
    """Return the robots' absolute namespaces (``r0`` -> ``/r0``), checked.

    Raises:
        ConfigError: for an empty list, an empty or repeated name, or a name that is not a ROS
            namespace (letters, digits, ``_`` and ``/``; no leading digit per token).

    """
    if not names:
        raise ConfigError('robots is empty; list the robot namespaces, e.g. [r0, r1]')
    out: list[str] = []
    for name in names:
        ns = '/' + str(name).strip().strip('/')
        tokens = ns[1:].split('/')
        if ns == '/' or not all(t and (t[0].isalpha() or t[0] == '_')
                                and all(c.isalnum() or c == '_' for c in t) for t in tokens):
            raise ConfigError(f'robots entry {name!r} is not a ROS namespace')
        if ns in out:
            raise ConfigError(f'robots lists {ns} twice')
        out.append(ns)
    return out


class Fleet:
    """The fleet node (its parameters) and one supervisor per robot, built in one context."""

    def __init__(self, context: Any = None, *, robots: Sequence[str] | None = None,
                 executor: str | None = None, robot_overrides: dict[str, list[Any]] | None = None,
                 diagnostics: str | None = None) -> None:
        """Read the fleet's parameters and build every robot's supervisor (blocks on nothing).

        ``robots`` / ``executor`` / ``diagnostics`` override the ``fleet`` node's parameters
        (``robots``, ``fleet_executor``, ``fleet_diagnostics``);
        ``robot_overrides`` maps a namespace to extra ``parameter_overrides`` (tests, bench).

        Raises:
            ConfigError: for a bad robots list, executor or diagnostics; what a supervisor
                raises for its parameters (named by the robot's namespace).

        """
        self.node = Node('fleet', context=context)
        declared = self.node.declare_parameter(
            'robots', robots if robots is not None else [''], ParameterDescriptor(
                description='robot namespaces; one supervisor per robot, /<ns>/supervisor',
                read_only=True)).value
        kind = self.node.declare_parameter(
            'fleet_executor', executor or EXECUTORS[0], ParameterDescriptor(
                description='executor of every robot: ' + ', '.join(EXECUTORS),
                read_only=True)).value
        if kind not in EXECUTORS:
            raise ConfigError(f'fleet_executor must be one of {list(EXECUTORS)}, '
                              f'got {kind!r}')
        diagnostics = self.node.declare_parameter(
            'fleet_diagnostics', diagnostics or DIAGNOSTICS[0], ParameterDescriptor(
                description='/diagnostics of the robots: batched (one array per period of '
                "every robot's status, from the fleet node) or per_robot", read_only=True)).value
        if diagnostics not in DIAGNOSTICS:
            raise ConfigError(f'fleet_diagnostics must be one of {list(DIAGNOSTICS)}, '
                              f'got {diagnostics!r}')
        self.executor_kind = str(kind)
        self.namespaces = robot_namespaces([n for n in declared if n])
        self.models = SharedModels()
        self.timers = SharedTimers(self.node, batch_diagnostics=diagnostics == 'batched')
        self.robots: dict[str, SupervisorNode] = {}
        overrides = robot_overrides or {}
        try:
            for ns in self.namespaces:
                try:
                    self.robots[ns] = SupervisorNode(
                        'supervisor', namespace=ns, context=context, models=self.models,
                        timers=self.timers, parameter_overrides=list(overrides.get(ns, [])))
                except ConfigError as exc:
                    raise ConfigError(f'{ns}/supervisor: {exc}') from None
        except BaseException:
            self.destroy_node()
            raise
        self.node.get_logger().info(
            f'{len(self.robots)} robots ({", ".join(self.namespaces)}) on the '
            f'{self.executor_kind} executor')

    @property
    def context(self) -> Any:
        """The rclpy context of every node of the fleet."""
        return self.node.context

    def nodes(self) -> list[Any]:
        """The fleet node and every robot's supervisor."""
        return [self.node, *self.robots.values()]

    def make_executor(self) -> Any:
        """Return the fleet's executor with every node added."""
        executor = make_executor(self.executor_kind, self.context)
        for node in self.nodes():
            executor.add_node(node)
        return executor

    @staticmethod
    def freeze_heap() -> None:
        """Move everything built so far out of the garbage collector's generations.

        Models, nodes and messages built at start live as long as the process; frozen, a full
        collection (rare: the per-state garbage has no cycles, so at N = 50 none ran in 5 s,
        docs/fleet.md) no longer walks them while the robots run.
        """
        gc.collect()
        gc.freeze()

    def report_error(self, where: str, exc: BaseException) -> None:
        """An exception escaped spin: which robot's is unknown, so every robot counts it."""
        for robot in self.robots.values():
            robot.report_error(where, exc)

    def publish_stop(self) -> None:
        """Publish the stop command on every robot (the answer to an escaped exception)."""
        for robot in self.robots.values():
            robot.publish_stop()

    def destroy_node(self) -> None:
        """Destroy every robot's supervisor, then the fleet node."""
        for robot in reversed(list(self.robots.values())):
            self.timers.remove_robot(robot)
            robot.destroy_node()
        self.robots.clear()
        self.node.destroy_node()


#: The fleet node's own parameters as :class:`Fleet` declares them (its ``--help``; each robot
#: declares the supervisor's).
FLEET_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('robots', [], 'robot namespaces; one supervisor per robot, /<ns>/supervisor',
              True, array_type='string'),
    ParamSpec('fleet_executor', EXECUTORS[0], 'executor of every robot: ' + ', '.join(EXECUTORS),
              True, choices=EXECUTORS),
    ParamSpec('fleet_diagnostics', DIAGNOSTICS[0], '/diagnostics of the robots: batched (one '
              "array per period of every robot's status, from the fleet node) or per_robot",
              True, choices=DIAGNOSTICS),
)


def main(args: list[str] | None = None) -> None:
    """Run the fleet until shutdown (``ros2 run selfstab_ros fleet``).

    ``--help`` prints the parameters and exits 0 before rclpy starts; exits 0 on Ctrl-C or an
    external shutdown, 2 with one line on stderr on a bad ``-p`` rule, params file or
    configuration (:func:`selfstab_ros.ros.executors.run_node`); spun on the fleet's one
    executor, its heap frozen first. A ``-p`` rule reaches the fleet node and every robot's
    supervisor, so it may name a parameter of either.
    """
    executable = Executable(
        'fleet',
        'Many supervised robots in one process: one supervisor per namespace in robots '
        '(/<ns>/supervisor), each with the topics, services and events of a supervisor '
        'process, all on one executor. Each robot takes the supervisor parameters below from '
        'the params file (/** for every robot, /<ns>/supervisor for one). See docs/fleet.md.',
        FLEET_PARAMETERS + tuple(supervisor_params.PARAMETERS),
        patterns=(('commands.*.linear.*', 'double'), ('commands.*.angular.*', 'double'),
                  ('commands.*', 'integer')),
        nodes=('supervisor',))

    def spin_fleet(fleet: Fleet) -> None:
        executor = fleet.make_executor()
        fleet.freeze_heap()
        try:
            spin(executor, fleet.context, fleet)
        finally:
            shut_down(executor, fleet.nodes())

    run_node('fleet', Fleet, args, spin_fleet, executable)


if __name__ == '__main__':
    main()
