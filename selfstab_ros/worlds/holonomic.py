"""A holonomic point-mass robot on a plane: state (x, y, vx, vy), Twist-like velocity commands.

The robot of an Odometry/Twist stack reduced to its arithmetic: it tracks a commanded planar
velocity (``cmd_vel``'s ``linear.x``, ``linear.y``) with a bounded acceleration, air drag slows it,
and a shove changes its velocity at once (a push). Pure numpy and seeded, so the same seed and
the same commands give the same trajectory.

Use::

    world = HolonomicWorld()
    state = world.reset(seed=3)                 # x, y, vx, vy
    state = world.step(world.command(EAST))     # or any (vx_cmd, vy_cmd)
    kick = world.shove()                        # a seeded random push; returns its delta-v

``COMMANDS`` are the discrete actions a supervisor chooses from (stop and the four directions at
``cruise`` speed); ``SAFE_HALF_WIDTH`` and ``LEGIT_HALF_WIDTH`` give the default boxes
|x|, |y| <= 1 (Z) and <= 3 (L) on position.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, InvalidInputError

FloatArray = NDArray[np.float64]

STATE_NAMES = ('x', 'y', 'vx', 'vy')
ACTIONS = ('stop', 'east', 'west', 'north', 'south')
STOP, EAST, WEST, NORTH, SOUTH = range(5)
#: Unit directions of the discrete actions (times ``cruise`` gives the command).
_DIRECTIONS = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
SAFE_HALF_WIDTH = 1.0
LEGIT_HALF_WIDTH = 3.0


@dataclass(frozen=True)
class HolonomicParams:
    """Physical parameters.

    Attributes:
        dt: control period (s).
        max_accel: the largest acceleration the drive gives (m/s^2).
        gain: velocity tracking gain (1/s): acceleration = gain * (command - velocity), clipped.
        drag: linear drag coefficient (1/s), acting on top of the drive.
        max_command: commands are clipped to this speed per axis (m/s).
        cruise: speed of the discrete ``COMMANDS`` (m/s).
        start_half_width: reset draws the position uniformly in this square, at rest.
        shove_speed: (low, high) magnitude of a random shove's velocity change (m/s).

    """

    dt: float = 0.1
    max_accel: float = 2.0
    gain: float = 4.0
    drag: float = 0.2
    max_command: float = 1.0
    cruise: float = 0.5
    start_half_width: float = 0.5
    shove_speed: tuple[float, float] = (1.0, 2.5)

    def __post_init__(self) -> None:
        for name in ('dt', 'max_accel', 'gain', 'max_command', 'cruise'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f'holonomic {name} must be finite and > 0, got {value!r}')
        if not (np.isfinite(self.drag) and self.drag >= 0):
            raise ConfigError(f'holonomic drag must be finite and >= 0, got {self.drag!r}')
        low, high = self.shove_speed
        if not (0 <= low <= high < np.inf):
            raise ConfigError(f'holonomic shove_speed must be 0 <= low <= high, got '
                              f'{self.shove_speed!r}')


class HolonomicWorld:
    """The point-mass robot; ``reset``, ``step``, ``shove``; state is (x, y, vx, vy)."""

    state_dim = 4
    n_actions = len(ACTIONS)
    stop_action = STOP

    def __init__(self, params: HolonomicParams | None = None) -> None:
        """Create a world at the origin, at rest; call :meth:`reset` to seed it."""
        self.params = params or HolonomicParams()
        self._rng = np.random.default_rng(0)
        self._state: FloatArray = np.zeros(4)

    @property
    def state(self) -> FloatArray:
        """A copy of the current state (x, y, vx, vy)."""
        return self._state.copy()

    def reset(self, seed: int | None = None, state: FloatArray | None = None) -> FloatArray:
        """Start an episode: at ``state`` if given, else at rest at a seeded random position."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if state is not None:
            s = np.asarray(state, dtype=np.float64)
            if s.shape != (4,) or not np.all(np.isfinite(s)):
                raise InvalidInputError(f'holonomic state must be 4 finite values, got {state!r}')
            self._state = s.copy()
        else:
            half = self.params.start_half_width
            self._state = np.concatenate([self._rng.uniform(-half, half, 2), np.zeros(2)])
        return self.state

    def command(self, action: int) -> FloatArray:
        """The velocity command (vx, vy) of a discrete action index."""
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise InvalidInputError(f'holonomic action {action!r} outside 0..{self.n_actions - 1}')
        return _DIRECTIONS[a] * self.params.cruise

    def step(self, action_vector: FloatArray) -> FloatArray:
        """Advance one control period under the velocity command (vx, vy); return the state."""
        cmd = np.asarray(action_vector, dtype=np.float64)
        if cmd.shape != (2,) or not np.all(np.isfinite(cmd)):
            raise InvalidInputError(
                f'holonomic command must be 2 finite values (vx, vy), got {action_vector!r}')
        p = self.params
        cmd = np.clip(cmd, -p.max_command, p.max_command)
        pos, vel = self._state[:2], self._state[2:]
        accel = np.clip(p.gain * (cmd - vel), -p.max_accel, p.max_accel) - p.drag * vel
        new_vel = vel + p.dt * accel
        new_pos = pos + p.dt * 0.5 * (vel + new_vel)
        self._state = np.concatenate([new_pos, new_vel])
        return self.state

    def step_action(self, action: int) -> FloatArray:
        """Advance one control period under a discrete action (see ``ACTIONS``)."""
        return self.step(self.command(action))

    def shove(self, delta_v: FloatArray | None = None) -> FloatArray:
        """Push the robot: add ``delta_v`` to its velocity, or a seeded random push; return it."""
        if delta_v is None:
            low, high = self.params.shove_speed
            angle = self._rng.uniform(0.0, 2 * np.pi)
            speed = self._rng.uniform(low, high)
            kick = speed * np.array([np.cos(angle), np.sin(angle)])
        else:
            kick = np.asarray(delta_v, dtype=np.float64)
            if kick.shape != (2,) or not np.all(np.isfinite(kick)):
                raise InvalidInputError(
                    f'holonomic shove must be 2 finite values (dvx, dvy), got {delta_v!r}')
        self._state = self._state + np.concatenate([np.zeros(2), kick])
        return kick.copy()


def step_batch(states: FloatArray, commands: FloatArray,
               params: HolonomicParams | None = None) -> FloatArray:
    """The same dynamics as :meth:`HolonomicWorld.step` for many (state, command) rows at once."""
    p = params or HolonomicParams()
    s = np.asarray(states, dtype=np.float64)
    cmd = np.clip(np.asarray(commands, dtype=np.float64), -p.max_command, p.max_command)
    vel = s[:, 2:]
    accel = np.clip(p.gain * (cmd - vel), -p.max_accel, p.max_accel) - p.drag * vel
    new_vel = vel + p.dt * accel
    new_pos = s[:, :2] + p.dt * 0.5 * (vel + new_vel)
    out: FloatArray = np.concatenate([new_pos, new_vel], axis=1)
    return out
