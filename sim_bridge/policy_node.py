"""The policy node: a trained policy on ``state``, one ``nominal_cmd`` per state.

``ros2 run selfstab_ros policy --ros-args -p world:=maze -p layout:=open``. The supervisor sits
between it and the robot exactly as in a robot stack. Policies (parameter ``policy``):

* ``qtable`` (maze default): the maze experiment's Q-table
  (``config/models/maze_<layout>_qtable.npz``); a state without a row (never trained on, e.g.
  after a push out of the safe square) gets a random move from a seeded generator, the paper's
  RL-only behaviour;
* ``heuristic`` (lander default): ``selfstab_ros.worlds.heuristic_lander``, Gymnasium's heuristic;
* ``mlp``: a trained lander network (``selfstab_ros.learning.mlp_policy``) from ``model_path``.

A malformed state gets the stop command, so lock-step pacing never stalls on it.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.ros.executors import run_node

_CONFIG = Path(__file__).resolve().parents[1] / 'config'
POLICIES = ('qtable', 'heuristic', 'mlp')
_STOP = {'maze': -1, 'lander': 0}
_DIM = {'maze': 2, 'lander': 8}


def resolve_path(path: str) -> Path:
    """Find a file as given, relative to the checkout, or in the installed package share."""
    candidates = [Path(path), _CONFIG.parent / path]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('selfstab_ros')) / path)
    except Exception:  # noqa: BLE001 -- ROS not sourced or the package not installed
        pass
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return Path(path)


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
        table = QTable.load(resolve_path(model_path or f'config/models/maze_{name}_qtable.npz'))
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
    net = MlpPolicy.load(resolve_path(model_path))
    return lambda state: int(net.action(state))


class PolicyNode(Node):
    """Publishes the policy's action for every state it receives."""

    def __init__(self, node_name: str = 'policy', **kwargs: Any) -> None:
        """Declare parameters, load the policy, create the topics."""
        super().__init__(node_name, **kwargs)

        def declare(name: str, default: Any, text: str) -> Any:
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text, read_only=True)).value

        self.world = declare('world', 'maze', 'maze or lander')
        layout = declare('layout', 'open', 'maze layout, picks the Q-table')
        policy = declare('policy', '', 'qtable | heuristic | mlp; empty: the world default')
        model_path = declare('model_path', '', 'policy file; empty: the default for the world')
        seed = declare('seed', 0, 'seeds the random moves of states without a Q-row')
        self.policy = make_policy(self.world, policy, layout, model_path, int(seed))
        self.stop = _STOP[self.world]
        self.dim = _DIM[self.world]
        self.count = 0
        self.rejected = 0
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._pub = self.create_publisher(Int32, 'nominal_cmd', qos)
        self.create_subscription(Float64MultiArray, 'state', self._on_state, qos)

    def _on_state(self, msg: Float64MultiArray) -> None:
        state = np.asarray(msg.data, dtype=np.float64)
        try:
            if state.shape != (self.dim,) or not np.all(np.isfinite(state)):
                raise ConfigError(f'state {list(msg.data)} is not {self.dim} finite values')
            action = self.policy(state)
        except SelfStabError as exc:
            self.rejected += 1
            self.get_logger().warning(f'{exc}; publishing stop', throttle_duration_sec=1.0)
            action = self.stop
        self.count += 1
        self._pub.publish(Int32(data=int(action)))


def main(args: list[str] | None = None) -> None:
    """Run the policy until shutdown (``ros2 run selfstab_ros policy``)."""
    run_node('policy', PolicyNode, args)


if __name__ == '__main__':
    main()
