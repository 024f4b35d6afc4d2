"""The lander environments the lander trainer and experiment run on, behind one small seam.

``gym``: Gymnasium's LunarLander-v3 (Box2D), the paper's environment. ``bullet``: our PyBullet
lander, which ``sim_bridge.envs`` registers with Gymnasium (so the Gymnasium path needs no
PyBullet, and this package never imports the simulation package). Both give
the 8-tuple state ``x, y, vx, vy, angle, angular_velocity, leg1, leg2`` and the actions
``0 noop, 1 left, 2 main, 3 right``. :class:`Gust` is the random perturbation: a lateral kick of
the lander's velocity.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.regions import Box

FloatArray = NDArray[np.float64]

STATE_NAMES = ('x', 'y', 'vx', 'vy', 'angle', 'angular_velocity', 'leg1', 'leg2')
ACTIONS = ('noop', 'left', 'main', 'right')
ENV_KINDS = ('gym', 'bullet')
#: The Gymnasium id of the PyBullet lander (registered by ``sim_bridge.envs``).
BULLET_LANDER_ID = 'selfstab/PyBulletLander-v0'
ENV_IDS = {'gym': 'LunarLander-v3', 'bullet': BULLET_LANDER_ID}
#: Gymnasium's observation-space bounds of LunarLander-v3: our legitimate region L.
GYM_LOW = (-2.5, -2.5, -10.0, -10.0, -2 * np.pi, -10.0, 0.0, 0.0)
GYM_HIGH = (2.5, 2.5, 10.0, 10.0, 2 * np.pi, 10.0, 1.0, 1.0)


def make_env(kind: str, **options: Any) -> Any:
    """Return a fresh Gymnasium-API lander environment of the given kind.

    Both kinds come from Gymnasium's registry: ``gym`` is LunarLander-v3, ``bullet`` the id
    the simulation package registers when ``sim_bridge.envs`` is imported (the ``selfstab``
    command does that for the experiments and training; this package never imports it).

    Raises:
        ConfigError: for an unknown kind, or when its simulator is not installed or registered.

    """
    from selfstab_ros.extras import gymnasium as gym
    if kind not in ENV_IDS:
        raise ConfigError(f'unknown lander env {kind!r}; choose one of {list(ENV_KINDS)}')
    env_id = ENV_IDS[kind]
    if env_id not in gym.envs.registration.registry:
        raise ConfigError(f'lander env {kind!r} ({env_id}) is not registered: the PyBullet '
                          'lander registers itself when sim_bridge.envs is imported (the '
                          'selfstab command does this for you)')
    try:
        return gym.make(env_id, **options)
    except gym.error.DependencyNotInstalled as exc:
        raise ConfigError(f'{env_id} needs a simulator that is not installed: {exc}') from None


def legitimate_region(env: Any) -> Box:
    """Return L: the environment's observation bounds (Gymnasium's for LunarLander-v3)."""
    space = getattr(env, 'observation_space', None)
    low = getattr(space, 'low', None)
    high = getattr(space, 'high', None)
    if low is None or high is None or np.shape(low) != (len(STATE_NAMES),):
        return Box(GYM_LOW, GYM_HIGH)
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    # float32 bounds (e.g. -6.2831855) are widened to float64 so a float32 state never fails L.
    return Box.from_bounds(np.nextafter(low, -np.inf), np.nextafter(high, np.inf))


def heuristic_policy(env: Any) -> Callable[[FloatArray], int]:
    """Return the heuristic controller as ``state -> action``.

    Gymnasium's shipped one for LunarLander-v3; for the PyBullet lander its port in
    ``selfstab_ros.worlds.heuristic_lander``.
    """
    inner = env.unwrapped
    if hasattr(inner, 'world'):
        from selfstab_ros.worlds.heuristic_lander import heuristic_action
        return lambda state: int(heuristic_action(np.asarray(state, dtype=np.float64)))
    from gymnasium.envs.box2d.lunar_lander import heuristic
    return lambda state: int(heuristic(inner, np.asarray(state)))  # type: ignore[no-untyped-call]


@dataclass(frozen=True)
class Gust:
    """A random lateral gust: with ``probability`` per step, add +-U(low, high) to vx.

    Speeds are in the observation's units of vx (Gymnasium scales world m/s by 0.2).
    """

    probability: float = 0.0
    low: float = 0.3
    high: float = 0.8

    def __post_init__(self) -> None:
        if not 0.0 <= self.probability <= 1.0:
            raise ConfigError(f'gust probability must be in [0, 1], got {self.probability}')
        if not 0.0 <= self.low <= self.high:
            raise ConfigError(f'gust speeds need 0 <= low <= high: {self.low}, {self.high}')

    def maybe_apply(self, env: Any, rng: np.random.Generator) -> float:
        """Kick the lander with ``probability``; return the kick in vx units (0.0 if none)."""
        if self.probability <= 0.0 or rng.random() >= self.probability:
            return 0.0
        kick = float(rng.uniform(self.low, self.high) * rng.choice((-1.0, 1.0)))
        apply_velocity_kick(env, kick)
        return kick


def apply_velocity_kick(env: Any, dvx: float) -> None:
    """Add ``dvx`` (observation units) to the lander's horizontal velocity.

    Raises:
        ConfigError: when the environment offers no way to push its lander.

    """
    inner = env.unwrapped
    world = getattr(inner, 'world', None)
    if world is not None and hasattr(world, 'shove'):
        from selfstab_ros.worlds import lander_model as lm
        # an impulse J changes the velocity by J / m; observation vx is world m/s * HALF_W / FPS
        world.shove((world.mass * dvx / (lm.HALF_W / lm.FPS), 0.0))
        return
    lander = getattr(inner, 'lander', None)
    if lander is None or not hasattr(lander, 'linearVelocity'):
        raise ConfigError(f'cannot push the lander of {type(inner).__name__}')
    from gymnasium.envs.box2d import lunar_lander as ll
    vel = lander.linearVelocity
    scale = (ll.VIEWPORT_W / ll.SCALE / 2) / ll.FPS
    lander.linearVelocity = (float(vel.x) + dvx / scale, float(vel.y))
    lander.awake = True
