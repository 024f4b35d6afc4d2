"""The policy node: a trained policy on ``state``, one ``nominal_cmd`` per state.

``ros2 run selfstab_ros policy --ros-args -p world:=maze -p layout:=open``. The supervisor sits
between it and the robot exactly as in a robot stack. Policies (parameter ``policy``):

* ``qtable`` (maze default): the maze experiment's Q-table
  (``config/models/maze_<layout>_qtable.npz``); a state without a row (never trained on, e.g.
  after a push out of the safe square) gets a random move from a seeded generator, the paper's
  RL-only behaviour;
* ``heuristic`` (lander default): ``selfstab_ros.worlds.heuristic_lander``, Gymnasium's heuristic;
* ``mlp``: a trained lander network (``selfstab_ros.learning.mlp_policy``) from ``model_path``.

A malformed state gets the stop command, so lock-step pacing never stalls on it. Parameters
are ``PARAMETERS`` (:mod:`selfstab_ros.ros.params`), QoS per topic included. Constructing the
node is cheap: :meth:`PolicyNode.configure` loads the policy, on the first spin
(``autostart``) or when called (``main`` calls it first, so a bad model path exits 2 with one
line); until then each state is answered with the stop command.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.ros.executors import run_node
from selfstab_ros.ros.params import (
    ParamSpec,
    QosDefault,
    declare_all,
    qos_profile,
    qos_specs,
    read_qos,
)

WORLDS = ('maze', 'lander')
POLICIES = ('qtable', 'heuristic', 'mlp')
_STOP = {'maze': -1, 'lander': 0}
_DIM = {'maze': 2, 'lander': 8}
#: The topics with configurable QoS (``qos.<topic>.*``): ``state`` in, ``nominal_cmd`` out.
QOS_TOPICS = {'state': QosDefault(10), 'nominal': QosDefault(10)}

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('autostart', True, 'load the policy on the first spin; false: only when '
              'configure() is called', True),
    ParamSpec('world', 'maze', 'maze or lander', True, choices=WORLDS),
    ParamSpec('layout', 'open', 'maze layout, picks the Q-table', True),
    ParamSpec('policy', '', 'qtable | heuristic | mlp; empty: the world default', True,
              choices=('', *POLICIES)),
    ParamSpec('model_path', '', 'policy file (looked up as selfstab_ros.resources.find '
              'does); empty: the default for the world', True),
    ParamSpec('seed', 0, 'seeds the random moves of states without a Q-row', True, 0,
              2**31 - 1),
    *qos_specs(QOS_TOPICS),
)


def make_policy(world: str, policy: str, layout: str, model_path: str,
                seed: int) -> Callable[[np.ndarray], int]:
    """Return ``state -> action`` for the configuration.

    Raises:
        ConfigError: an unknown world or policy, or a policy that does not fit the world.
        ModelFormatError: the model file is missing or unreadable.

    """
    if world not in _STOP:
        raise ConfigError(f'world must be maze or lander, got {world!r}')
    policy = policy or ('qtable' if world == 'maze' else 'heuristic')
    if policy not in POLICIES:
        raise ConfigError(f'policy must be one of {POLICIES}, got {policy!r}')
    if policy == 'qtable':
        if world != 'maze':
            raise ConfigError('the qtable policy drives the maze only')
        from selfstab_ros.learning.qlearning import QTable

        name = Path(layout).stem.removeprefix('maze_') if os.sep in layout else layout
        default = f'config/models/maze_{name}_qtable.npz'
        table = QTable.load(resources.find(model_path or default, cwd=bool(model_path)))
        rng = np.random.default_rng(seed)

        def qtable_action(state: np.ndarray) -> int:
            action = table.action(state)
            return int(rng.integers(0, 4)) if action is None else int(action)
        return qtable_action
    if world != 'lander':
        raise ConfigError(f'the {policy} policy drives the lander only')
    if policy == 'heuristic':
        from selfstab_ros.worlds.heuristic_lander import heuristic_action
        return heuristic_action
    from selfstab_ros.learning.mlp_policy import MlpPolicy

    if not model_path:
        raise ConfigError('policy mlp needs model_path')
    net = MlpPolicy.load(resources.find(model_path, cwd=True))
    return lambda state: int(net.action(state))


class PolicyNode(Node):
    """Publishes the policy's action for every state it receives."""

    def __init__(self, node_name: str = 'policy', **kwargs: Any) -> None:
        """Declare parameters and create the topics; the policy loads in :meth:`configure`.

        Raises:
            ConfigError: a parameter is out of range or not one of its choices.

        """
        super().__init__(node_name, **kwargs)
        self.values = values = declare_all(self, PARAMETERS)
        self.world = str(values['world'])
        self.policy: Callable[[np.ndarray], int] | None = None
        self.stop = _STOP[self.world]
        self.dim = _DIM[self.world]
        self.count = 0
        self.rejected = 0
        qos = read_qos(values, QOS_TOPICS)
        self._pub = self.create_publisher(Int32, 'nominal_cmd', qos_profile(qos['nominal']))
        self.create_subscription(Float64MultiArray, 'state', self._on_state,
                                 qos_profile(qos['state']))
        self._autostart = (self.create_timer(0.0, self._configure_on_spin)
                           if values['autostart'] else None)

    def configure(self) -> PolicyNode:
        """Load the policy (once); return the node.

        Raises:
            ConfigError: the policy does not fit the world, or its file is nowhere
                :func:`selfstab_ros.resources.find` looks (one line listing where).
            ModelFormatError: the policy file is unreadable.

        """
        if self.policy is None:
            v = self.values
            self.policy = make_policy(self.world, str(v['policy']), str(v['layout']),
                                      str(v['model_path']), int(v['seed']))
            self.get_logger().info(f'configured: {self.world} policy '
                                   f'{v["policy"] or "(world default)"}')
        return self

    def _configure_on_spin(self) -> None:
        if self._autostart is not None:
            self.destroy_timer(self._autostart)
            self._autostart = None
        try:
            self.configure()
        except SelfStabError as exc:
            self.get_logger().error(f'cannot configure: {exc}; answering every state with '
                                    'the stop command')

    def _on_state(self, msg: Float64MultiArray) -> None:
        state = np.asarray(msg.data, dtype=np.float64)
        try:
            if state.shape != (self.dim,) or not np.all(np.isfinite(state)):
                raise ConfigError(f'state {list(msg.data)} is not {self.dim} finite values')
            if self.policy is None:
                raise ConfigError('not configured (no policy loaded)')
            action = self.policy(state)
        except SelfStabError as exc:
            self.rejected += 1
            self.get_logger().warning(f'{exc}; publishing stop', throttle_duration_sec=1.0)
            action = self.stop
        self.count += 1
        self._pub.publish(Int32(data=int(action)))


def main(args: list[str] | None = None) -> None:
    """Run the policy until shutdown (``ros2 run selfstab_ros policy``)."""
    def configure_and_spin(node: PolicyNode) -> None:
        node.configure()  # a bad model path exits 2 with one line before any spinning
        rclpy.spin(node)

    run_node('policy', PolicyNode, args, configure_and_spin)


if __name__ == '__main__':
    main()
