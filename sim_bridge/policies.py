"""The nominal policies the policy node runs, without ROS: ``make_policy`` (state -> action).

The policy node (:mod:`sim_bridge.policy_node`) and the in-process twin of the deployed graph
(:mod:`sim_bridge.twin`) both build their policy here, from the same parameter values.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.paramspec import ParamSpec, QosDefault, qos_specs

WORLDS = ('maze', 'lander')
POLICIES = ('qtable', 'heuristic', 'mlp')
STOP = {'maze': -1, 'lander': 0}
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
    if world not in STOP:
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
