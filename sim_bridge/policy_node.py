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

from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.paramspec import read_qos
from selfstab_ros.ros.executors import Executable, run_node
from selfstab_ros.ros.params import declare_all, qos_profile
from sim_bridge.policies import (  # noqa: F401 -- re-exported: the node's parameters
    PARAMETERS,
    POLICIES,
    QOS_TOPICS,
    STOP,
    WORLDS,
    make_policy,
)

_STOP = STOP
_DIM = {'maze': 2, 'lander': 8}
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
    """Run the policy until shutdown (``ros2 run selfstab_ros policy``).

    ``--help`` prints the parameters and exits 0 before rclpy starts; a bad ``-p`` rule,
    params file or model path exits 2 with one line
    (:func:`selfstab_ros.ros.executors.run_node`).
    """
    executable = Executable(
        'policy',
        'A trained policy on state: one nominal_cmd per state received (the maze Q-table, '
        'the lander heuristic or a trained network); the supervisor sits between it and the '
        'robot. See docs/sim.md.', PARAMETERS)

    def configure_and_spin(node: PolicyNode) -> None:
        node.configure()  # a bad model path exits 2 with one line before any spinning
        rclpy.spin(node)

    run_node('policy', PolicyNode, args, configure_and_spin, executable)


if __name__ == '__main__':
    main()
