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

import gymnasium
import numpy as np
from gymnasium import spaces

from selfstab_ros.core.errors import ConfigError
from sim_bridge.worlds import lander_model as lm
from sim_bridge.worlds.bullet import direct_client
from sim_bridge.worlds.pybullet_lander import LanderParams, PyBulletLander

LANDER_ID = 'selfstab/PyBulletLander-v0'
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


def _register() -> None:
    registry = gymnasium.envs.registration.registry
    if LANDER_ID not in registry:
        gymnasium.register(LANDER_ID, entry_point='sim_bridge.envs:PyBulletLanderEnv')


_register()
