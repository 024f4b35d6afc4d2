"""The fleet host: many supervised robots in one process, on one executor.

``ros2 run selfstab_ros fleet --ros-args --params-file config/fleet_grid.yaml`` starts one
:class:`SupervisorNode` per entry of the ``fleet`` node's ``robots`` parameter, each named
``supervisor`` in its own namespace (``r0`` -> ``/r0/supervisor``), so each robot has exactly
the topics, services, diagnostics and events a single supervisor process has. Their parameters
come from the same file as ROS applies it to any node: ``/**`` for every robot, then the
robot's own ``/<namespace>/supervisor`` section. Robots that name the same model file share one
loaded copy while they only read it; a robot that learns (``learning: true``, or ``~/learn``
later) gets a copy of its own. See docs/fleet.md (layout, executor choice, deployment).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.ros.executors import make_executor, run_node, spin
from selfstab_ros.supervisor.node import SupervisorNode

__all__ = ['EXECUTORS', 'Fleet', 'SharedModels', 'main', 'robot_namespaces']

#: the fleet's executors; the default is the first (the evidence is in docs/fleet.md)
EXECUTORS = ('events', 'single_threaded')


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


def robot_namespaces(names: Sequence[str]) -> list[str]:
    """Return the robots' absolute namespaces (``r0`` -> ``/r0``), checked.

    Raises:
        ConfigError: for an empty list, an empty or repeated name, or a name that is not a ROS
            namespace (letters, digits, ``_`` and ``/``; no leading digit per token).

    """
    if not names:
        raise ConfigError('fleet: robots is empty; list the robot namespaces, e.g. [r0, r1]')
    out: list[str] = []
    for name in names:
        ns = '/' + str(name).strip().strip('/')
        tokens = ns[1:].split('/')
        if ns == '/' or not all(t and (t[0].isalpha() or t[0] == '_')
                                and all(c.isalnum() or c == '_' for c in t) for t in tokens):
            raise ConfigError(f'fleet: robots entry {name!r} is not a ROS namespace')
        if ns in out:
            raise ConfigError(f'fleet: robots lists {ns} twice')
        out.append(ns)
    return out


class Fleet:
    """The fleet node (its parameters) and one supervisor per robot, built in one context."""

    def __init__(self, context: Any = None, *, robots: Sequence[str] | None = None,
                 executor: str | None = None, robot_overrides: dict[str, list[Any]] | None = None
                 ) -> None:
        """Read the fleet's parameters and build every robot's supervisor (blocks on nothing).

        ``robots`` / ``executor`` override the ``fleet`` node's parameters;
        ``robot_overrides`` maps a namespace to extra ``parameter_overrides`` (tests, bench).

        Raises:
            ConfigError: for a bad robots list or executor; what a supervisor raises for its
                parameters (named by the robot's namespace).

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
            raise ConfigError(f'fleet: fleet_executor must be one of {list(EXECUTORS)}, '
                              f'got {kind!r}')
        self.executor_kind = str(kind)
        self.namespaces = robot_namespaces([n for n in declared if n])
        self.models = SharedModels()
        self.robots: dict[str, SupervisorNode] = {}
        overrides = robot_overrides or {}
        try:
            for ns in self.namespaces:
                try:
                    self.robots[ns] = SupervisorNode(
                        'supervisor', namespace=ns, context=context, models=self.models,
                        parameter_overrides=list(overrides.get(ns, [])))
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
            robot.destroy_node()
        self.robots.clear()
        self.node.destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the fleet until shutdown (``ros2 run selfstab_ros fleet``)."""

    def spin_fleet(fleet: Fleet) -> None:
        spin(fleet.make_executor(), fleet.context, fleet)

    run_node('fleet', Fleet, args, spin_fleet)


if __name__ == '__main__':
    main()
