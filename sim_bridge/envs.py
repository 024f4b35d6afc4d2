"""The PyBullet worlds as ``gymnasium.Env``, so RL users can train on them directly.

* ``PyBulletLanderEnv`` (id ``selfstab/PyBulletLander-v0``): LunarLander-v3's observation and
  action spaces, reward and termination, on the PyBullet lander.
* ``PyBulletGridEnv`` (id ``selfstab/PyBulletGrid-v0``): the grid robot on a maze layout.

Both own one headless PyBullet client each, pass ``gymnasium.utils.env_checker.check_env``, and
give the same trajectory for the same seed. ``env.unwrapped.world`` is the world, for
perturbations (``world.shove``, ``world.gust``, ``world.perturb``).
"""
from __future__ import annotations

from typing import Any

from selfstab_ros.extras import gymnasium

import numpy as np
from gymnasium import spaces

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.learning.lander_envs import BULLET_LANDER_ID
from selfstab_ros.worlds import lander_model as lm
from selfstab_ros.worlds import maze
from sim_bridge.worlds.bullet import direct_client
from sim_bridge.worlds.pybullet_grid import GridParams, PyBulletGrid
from sim_bridge.worlds.pybullet_lander import LanderParams, PyBulletLander

LANDER_ID = BULLET_LANDER_ID
GRID_ID = 'selfstab/PyBulletGrid-v0'


def _world_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


class PyBulletLanderEnv(gymnasium.Env[np.ndarray, np.int64]):
    """LunarLander-v3 on PyBullet: 8-tuple observation, 4 discrete actions, v3's reward.

    ``info`` carries ``outcome`` (``landed``, ``crash``, ``illegitimate``, ``timeout`` or None)
    and ``steps``. Episodes are truncated at ``max_episode_steps`` (1000, as registered for
    LunarLander-v3). Observations are float32 and clipped to v3's observation bounds (the
    world's own state is not clipped).
    """

    metadata = {'render_modes': [], 'render_fps': int(lm.FPS)}

    def __init__(self, params: LanderParams | None = None, max_episode_steps: int = 1000,
                 render_mode: str | None = None) -> None:
        """Create the env with its own headless physics client."""
        if render_mode is not None:
            raise ConfigError(f'PyBulletLanderEnv does not render (render_mode={render_mode!r})')
        if max_episode_steps < 1:
            raise ConfigError(f'max_episode_steps must be >= 1, got {max_episode_steps}')
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps)
        self.observation_space = spaces.Box(lm.OBS_LOW.astype(np.float32),
                                            lm.OBS_HIGH.astype(np.float32), dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._client = direct_client()
        self.world = PyBulletLander(self._client, params)
        self._steps = 0

    def _obs(self, state: np.ndarray) -> np.ndarray:
        return np.clip(state, lm.OBS_LOW, lm.OBS_HIGH).astype(np.float32)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` are the world's reset options (start overrides)."""
        super().reset(seed=seed)
        state = self.world.reset(seed=_world_seed(self.np_random), options=options)
        self._steps = 0
        return self._obs(state), {'outcome': None, 'steps': 0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one action; return observation, reward, terminated, truncated, info."""
        result = self.world.step(int(action))
        self._steps += 1
        truncated = not result.terminated and self._steps >= self.max_episode_steps
        outcome = 'timeout' if truncated else result.outcome
        return (self._obs(result.state), float(result.reward), result.terminated, truncated,
                {'outcome': outcome, 'steps': self._steps})

    def close(self) -> None:
        """Release the physics client."""
        if self._client is not None:
            self.world.close()
            self._client.disconnect()
            self._client = None


class PyBulletGridEnv(gymnasium.Env[np.ndarray, np.int64]):
    """The grid robot on a maze layout, with the maze experiment's rules and perturbations.

    Observation ``[row, col]`` (int64; after leaving the grid, the off-grid cell, so the space
    is the grid widened by ``perturb_max``), actions N S E W = 0..3. After each step that does
    not end the episode the robot is perturbed with probability ``rules.perturb_prob``
    (physically, see ``PyBulletGrid.push``); ``info['perturbation']`` describes it. Rewards and
    the step limit are ``rules``' (``maze.MazeParams``).
    """

    metadata = {'render_modes': [], 'render_fps': 4}

    def __init__(self, layout: maze.MazeLayout | str = 'open', params: GridParams | None = None,
                 rules: maze.MazeParams | None = None, render_mode: str | None = None) -> None:
        """Create the env with its own headless physics client."""
        if render_mode is not None:
            raise ConfigError(f'PyBulletGridEnv does not render (render_mode={render_mode!r})')
        self.render_mode = render_mode
        self.rules = rules or maze.MazeParams()
        self._client = direct_client()
        self.world = PyBulletGrid(self._client, layout, params, self.rules)
        reach = self.world.params.perturb_max
        lay = self.world.layout
        self.observation_space = spaces.Box(
            np.array([1 - reach, 1 - reach], dtype=np.int64),
            np.array([lay.rows + reach, lay.cols + reach], dtype=np.int64), dtype=np.int64)
        self.action_space = spaces.Discrete(4)
        self._steps = 0

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start in a uniformly drawn safe cell; ``options={'cell': (row, col)}`` overrides."""
        super().reset(seed=seed)
        state = self.world.reset(seed=_world_seed(self.np_random), options=options)
        self._steps = 0
        return state.astype(np.int64), {'outcome': None, 'perturbation': None, 'steps': 0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Drive one cell, then maybe perturb; return obs, reward, terminated, truncated, info."""
        result = self.world.step(int(action))
        self._steps += 1
        state, reward, terminated, outcome = (result.state, result.reward, result.terminated,
                                              result.outcome)
        push = None
        if not terminated and self.np_random.random() < self.rules.perturb_prob:
            pert = self.world.perturb(self.np_random)
            state = pert.after
            cell = (int(state[0]), int(state[1]))
            push = {'kind': pert.kind, 'before': pert.before.tolist(), 'after': state.tolist(),
                    'extent': self.world.layout.distance_to_safety(cell),
                    'legitimate': self.world.layout.in_grid(cell)}
            if not push['legitimate']:
                terminated, outcome = True, maze.OUTCOME_ILLEGITIMATE
                reward = self.rules.illegitimate_reward
            elif cell == self.world.layout.goal:
                terminated, outcome = True, maze.OUTCOME_GOAL
                reward = self.rules.goal_reward
        truncated = not terminated and self._steps >= self.rules.step_limit
        if truncated:
            outcome = maze.OUTCOME_TIMEOUT
        info = {'outcome': outcome, 'perturbation': push, 'steps': self._steps}
        return state.astype(np.int64), float(reward), terminated, truncated, info

    def close(self) -> None:
        """Release the physics client."""
        if self._client is not None:
            self.world.close()
            self._client.disconnect()
            self._client = None


def _register() -> None:
    registry = gymnasium.envs.registration.registry
    if LANDER_ID not in registry:
        gymnasium.register(LANDER_ID, entry_point='sim_bridge.envs:PyBulletLanderEnv')
    if GRID_ID not in registry:
        gymnasium.register(GRID_ID, entry_point='sim_bridge.envs:PyBulletGridEnv')


_register()
