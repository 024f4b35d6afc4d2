"""A differential-drive (unicycle) base on a plane: state (x, y, yaw, v, w), Twist commands.

The TurtleBot-like base of an Odometry/Twist stack reduced to its arithmetic, as
``worlds/holonomic.py`` is for a holonomic point:

* state ``(x, y, yaw, v, w)``: the pose (Odometry ``pose.pose.position.x/y``, the yaw of its
  orientation quaternion in [-pi, pi)) and the actual forward and turn rates
  (``twist.twist.linear.x``, ``twist.twist.angular.z``);
* command ``(v_cmd, w_cmd)`` (``cmd_vel``'s ``linear.x`` and ``angular.z``), tracked with
  bounded linear and angular acceleration (no drag: a commanded velocity holds). Like a real
  base driver, a command older than ``cmd_timeout`` is replaced by zero and the base brakes:
  :meth:`DiffDriveWorld.step` with ``None`` means that no fresh command came this period;
* a shove (:meth:`DiffDriveWorld.shove`) sets the pose and velocities at once; a seeded
  random shove lands in a band outside Z, inside L, at a random heading and turn rate.

``ACTIONS`` are what a supervisor chooses from: forward and back at ``cruise`` (0.3 m/s, a
typical indoor speed: a TurtleBot3 Burger tops out at 0.22, a Kobuki at 0.7), turn left and
right at ``turn_rate`` (1 rad/s) and brake (the zero command, which the base's stop
command is too). ``WaypointPolicy`` stands in for the learned
policy: inside Z (where it was trained) it turns towards a seeded waypoint, then drives to it
and sometimes waits there; outside Z it acts at random, as the paper's RL-only robot does
without a Q-row. Pure numpy and seeded: the same seed and commands give the same trajectory.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, InvalidInputError

FloatArray = NDArray[np.float64]

STATE_NAMES = ('x', 'y', 'yaw', 'v', 'w')
ACTIONS = ('forward', 'back', 'left', 'right', 'brake')
FORWARD, BACK, LEFT, RIGHT, BRAKE = range(5)
SAFE_HALF_WIDTH = 1.0
LEGIT_HALF_WIDTH = 3.0


def wrap_angle(angle: float) -> float:
    """Return an angle wrapped to [-pi, pi)."""
    return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class DiffDriveParams:
    """Physical parameters of the base.

    Attributes:
        dt: control period (s).
        linear_accel: the largest |dv/dt| of the motor controller (m/s^2).
        angular_accel: the largest |dw/dt| (rad/s^2).
        max_linear: commands are clipped to this forward speed (m/s).
        max_angular: and to this turn rate (rad/s).
        cmd_timeout: a command older than this is replaced by zero (s).
        cruise: forward speed of ``forward`` and ``back`` (m/s).
        turn_rate: turn rate of ``left`` and ``right`` (rad/s).
        start_half_width: reset draws the position in this square, at rest.
        shove_band: a random shove lands at a Chebyshev distance from the origin in this
            range (m): outside Z (half width 1), inside L (half width 3).
        shove_speed: the largest forward speed a random shove leaves (m/s).
        shove_spin: the largest turn rate a random shove leaves (rad/s).

    """

    dt: float = 0.1
    linear_accel: float = 1.0
    angular_accel: float = 3.0
    max_linear: float = 0.5
    max_angular: float = 2.5
    cmd_timeout: float = 0.5
    cruise: float = 0.3
    turn_rate: float = 1.0
    start_half_width: float = 0.5
    shove_band: tuple[float, float] = (1.2, 2.4)
    shove_speed: float = 0.2
    shove_spin: float = 1.5

    def __post_init__(self) -> None:
        for name in ('dt', 'linear_accel', 'angular_accel', 'max_linear', 'max_angular',
                     'cmd_timeout', 'cruise', 'turn_rate'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f'diff-drive {name} must be finite and > 0, got {value!r}')
        for name in ('start_half_width', 'shove_speed', 'shove_spin'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f'diff-drive {name} must be finite and >= 0, got {value!r}')
        low, high = self.shove_band
        if not 0 <= low <= high < math.inf:
            raise ConfigError(f'diff-drive shove_band must be 0 <= low <= high, got '
                              f'{self.shove_band!r}')


class DiffDriveWorld:
    """The unicycle base; ``reset``, ``step``, ``shove``; state is (x, y, yaw, v, w)."""

    state_dim = 5
    n_actions = len(ACTIONS)
    stop_action = BRAKE

    def __init__(self, params: DiffDriveParams | None = None) -> None:
        """Create a base at the origin, at rest; call :meth:`reset` to seed it."""
        self.params = params or DiffDriveParams()
        self._rng = np.random.default_rng(0)
        self._state: FloatArray = np.zeros(5)
        self._cmd: FloatArray = np.zeros(2)
        self._cmd_age = math.inf

    @property
    def state(self) -> FloatArray:
        """A copy of the current state (x, y, yaw, v, w)."""
        return self._state.copy()

    def reset(self, seed: int | None = None, state: FloatArray | None = None) -> FloatArray:
        """Start an episode: at ``state`` if given, else at rest in a seeded pose near Z's centre.

        The command is forgotten (the base waits for a fresh one, braking meanwhile).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if state is not None:
            self._state = self._checked(state, 'state')
        else:
            half = self.params.start_half_width
            xy = self._rng.uniform(-half, half, 2)
            yaw = self._rng.uniform(-math.pi, math.pi)
            self._state = np.array([xy[0], xy[1], yaw, 0.0, 0.0])
        self._cmd = np.zeros(2)
        self._cmd_age = math.inf
        return self.state

    @staticmethod
    def _checked(value: FloatArray, what: str) -> FloatArray:
        s = np.array(value, dtype=np.float64)
        if s.shape != (5,) or not np.all(np.isfinite(s)):
            raise InvalidInputError(f'diff-drive {what} must be 5 finite values (x, y, yaw, '
                                    f'v, w), got {value!r}')
        s[2] = wrap_angle(s[2])
        return s

    def command(self, action: int) -> FloatArray:
        """The command (v_cmd, w_cmd) of a discrete action index (see ``ACTIONS``)."""
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise InvalidInputError(f'diff-drive action {action!r} outside 0..'
                                    f'{self.n_actions - 1}')
        p = self.params
        table = ((p.cruise, 0.0), (-p.cruise, 0.0), (0.0, p.turn_rate), (0.0, -p.turn_rate),
                 (0.0, 0.0))
        return np.array(table[a], dtype=np.float64)

    def step(self, cmd: FloatArray | None) -> FloatArray:
        """Advance one control period; ``cmd`` the fresh command, or None (none came)."""
        p = self.params
        if cmd is not None:
            c = np.asarray(cmd, dtype=np.float64)
            if c.shape != (2,) or not np.all(np.isfinite(c)):
                raise InvalidInputError(f'diff-drive command must be 2 finite values (v, w), '
                                        f'got {cmd!r}')
            self._cmd = np.array([np.clip(c[0], -p.max_linear, p.max_linear),
                                  np.clip(c[1], -p.max_angular, p.max_angular)])
            self._cmd_age = 0.0
        else:
            self._cmd_age += p.dt
        target = self._cmd if self._cmd_age < p.cmd_timeout else np.zeros(2)
        self._state = step_batch(self._state[None, :], target[None, :], p)[0]
        return self.state

    def step_action(self, action: int) -> FloatArray:
        """Advance one control period under a discrete action."""
        return self.step(self.command(action))

    def random_landing(self, rng: np.random.Generator | None = None) -> FloatArray:
        """Draw where a random shove lands: in the shove band, any heading and turn rate.

        ``rng``: the generator to draw from (default: the world's, which resets draw from too;
        a generator of its own gives the same landings whatever happened in between).
        """
        p = self.params
        low, high = p.shove_band
        rng = rng if rng is not None else self._rng
        reach = rng.uniform(low, high)
        along = rng.uniform(-reach, reach)
        side = int(rng.integers(4))
        x, y = ((reach, along), (-reach, along), (along, reach), (along, -reach))[side]
        return np.array([x, y, rng.uniform(-math.pi, math.pi),
                         rng.uniform(-p.shove_speed, p.shove_speed),
                         rng.uniform(-p.shove_spin, p.shove_spin)])

    def shove(self, landing: FloatArray | None = None) -> FloatArray:
        """Push the robot to ``landing`` (x, y, yaw, v, w), or a seeded random one; return it.

        The command in force stays (the base keeps driving it until it times out).
        """
        self._state = self._checked(self.random_landing() if landing is None else landing,
                                    'shove landing')
        return self.state


def step_batch(states: FloatArray, commands: FloatArray,
               params: DiffDriveParams | None = None) -> FloatArray:
    """The dynamics of :meth:`DiffDriveWorld.step` for many (state, target command) rows.

    Velocities move toward the command by at most the acceleration bound over the period; the
    pose integrates the mean velocities along the mid-period heading.
    """
    p = params or DiffDriveParams()
    s = np.asarray(states, dtype=np.float64)
    c = np.asarray(commands, dtype=np.float64)
    v, w = s[:, 3], s[:, 4]
    dv, dw = p.linear_accel * p.dt, p.angular_accel * p.dt
    v2 = v + np.clip(c[:, 0] - v, -dv, dv)
    w2 = w + np.clip(c[:, 1] - w, -dw, dw)
    v_mean, w_mean = 0.5 * (v + v2), 0.5 * (w + w2)
    heading = s[:, 2] + 0.5 * w_mean * p.dt
    out = np.empty_like(s)
    out[:, 0] = s[:, 0] + v_mean * np.cos(heading) * p.dt
    out[:, 1] = s[:, 1] + v_mean * np.sin(heading) * p.dt
    out[:, 2] = (s[:, 2] + w_mean * p.dt + math.pi) % (2.0 * math.pi) - math.pi
    out[:, 3] = v2
    out[:, 4] = w2
    return out


class WaypointPolicy:
    """The learned policy's stand-in: drive to seeded random waypoints inside Z.

    Inside ``trained`` (|x|, |y| <= 1, where it was trained) it turns towards the waypoint
    while the heading error exceeds ``aim`` and drives forward otherwise; a waypoint close
    behind it (within ``back_reach``, more than ``back_angle`` off the heading) is approached
    backwards. At a reached waypoint it waits (``BRAKE``) for ``pause`` steps with probability
    ``pause_chance``. Outside ``trained`` it acts at random: a random action (brake included),
    redrawn with probability ``redraw`` per step.
    """

    def __init__(self, seed: int = 0, *, area: float = 0.7, reach: float = 0.1,
                 aim: float = 0.25, back_reach: float = 0.4, back_angle: float = 2.6,
                 trained: float = SAFE_HALF_WIDTH, redraw: float = 0.1, pause: int = 10,
                 pause_chance: float = 0.5) -> None:
        """Draw the first waypoint."""
        self._rng = np.random.default_rng(seed)
        self.area, self.reach, self.aim = area, reach, aim
        self.back_reach, self.back_angle = back_reach, back_angle
        self.trained, self.redraw = trained, redraw
        self.pause, self.pause_chance = pause, pause_chance
        self._paused = 0
        self.waypoint: FloatArray = self._rng.uniform(-area, area, 2)
        self._random_action = int(self._rng.integers(len(ACTIONS)))

    def choose(self, state: FloatArray) -> int:
        """Return the action index for ``state`` (x, y, yaw, v, w)."""
        x, y, yaw = float(state[0]), float(state[1]), float(state[2])
        if max(abs(x), abs(y)) > self.trained:
            if self._rng.random() < self.redraw:
                self._random_action = int(self._rng.integers(len(ACTIONS)))
            return self._random_action
        if self._paused > 0:
            self._paused -= 1
            return BRAKE
        dx, dy = self.waypoint[0] - x, self.waypoint[1] - y
        if math.hypot(dx, dy) < self.reach:
            self.waypoint = self._rng.uniform(-self.area, self.area, 2)
            dx, dy = self.waypoint[0] - x, self.waypoint[1] - y
            if self._rng.random() < self.pause_chance:
                self._paused = self.pause - 1
                return BRAKE
        error = wrap_angle(math.atan2(dy, dx) - yaw)
        if abs(error) > self.back_angle and math.hypot(dx, dy) < self.back_reach:
            return BACK
        if abs(error) > self.aim:
            return LEFT if error > 0 else RIGHT
        return FORWARD
