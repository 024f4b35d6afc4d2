"""The grid robot: a PyBullet body driven cell to cell in a maze whose walls are static bodies.

Cell (row, col) has its centre at x = col, y = -row (metres; N, which decreases the row, is +y).
The robot is a square block on two prismatic joints (x, y) of a fixed base, so it slides in the
plane without turning; each wall of the layout (``selfstab_ros.worlds.maze``) is a static box on
the edge between its two cells (grouped 16 to a static body, which keeps the broadphase
small). The layout's outer frame blocks nothing, as in the maze: moving across it leaves the
grid (L fails).

One action = velocity control of both joints towards the next cell's centre (a P law with a
speed and force limit) for at most ``move_time``; a wall in the way stops the block, which then
settles back to the centre of the cell it is in. The state is read from the pose: the rounded
position. Perturbations are physical: an ``impulse`` sets the block sliding in one of N S E W
under Coulomb-like friction, fast enough to travel k cells (walls stop it); a ``displacement``
lifts it k cells over whatever is in between (the maze experiment's model). Either way it
settles on the nearest cell centre, inside the unsafe ring or off the grid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.worlds import maze
from sim_bridge.worlds.base import FloatArray, Perturbation, StepResult, WorldError

_X, _Y = 0, 1
_COMPOUND_MAX = 16
PERTURB_KINDS = ('impulse', 'displacement')


@dataclass(frozen=True)
class GridParams:
    """Physical parameters of the grid robot.

    Attributes:
        physics_hz: physics steps per simulated second.
        half_size: half the block's side (m); a cell is 1 m.
        wall_thickness: m.
        mass: kg.
        gain: P gain of the velocity law (1/s).
        max_speed: m/s.
        max_force: N, the drive's force limit.
        friction_force: N, the sliding friction after an impulse.
        control_period: s of simulated time one action takes; the robot rests in its cell
            for what the motion leaves of it (so the clock advances evenly, also for stop).
        move_time: s, the most one action may take to reach the next cell.
        settle_time: s, the most settling on a cell centre may take (move_time + settle_time
            <= control_period).
        tolerance: m, how close to a centre counts as arrived.
        perturb_kind: ``impulse`` or ``displacement``.
        perturb_max: a perturbation pushes k cells, k uniform in 1..perturb_max.

    """

    physics_hz: float = 120.0
    half_size: float = 0.3
    wall_thickness: float = 0.1
    mass: float = 1.0
    gain: float = 12.0
    max_speed: float = 6.0
    max_force: float = 200.0
    friction_force: float = 10.0
    control_period: float = 1.0
    move_time: float = 0.6
    settle_time: float = 0.4
    tolerance: float = 0.03
    perturb_kind: str = 'impulse'
    perturb_max: int = 6

    def __post_init__(self) -> None:
        if self.perturb_kind not in PERTURB_KINDS:
            raise ConfigError(f'perturb_kind must be one of {PERTURB_KINDS}, got '
                              f'{self.perturb_kind!r}')
        if self.perturb_max < 1:
            raise ConfigError(f'perturb_max must be >= 1, got {self.perturb_max}')
        if not 0.0 < self.half_size < 0.5 - self.wall_thickness / 2:
            raise ConfigError(f'half_size must be in (0, {0.5 - self.wall_thickness / 2}), got '
                              f'{self.half_size}')
        if self.move_time + self.settle_time > self.control_period + 1e-9:
            raise ConfigError(f'move_time + settle_time must be <= control_period, got '
                              f'{self.move_time} + {self.settle_time} > {self.control_period}')
        for name in ('physics_hz', 'mass', 'gain', 'max_speed', 'max_force', 'friction_force',
                     'move_time', 'settle_time', 'tolerance'):
            if not getattr(self, name) > 0:
                raise ConfigError(f'{name} must be > 0, got {getattr(self, name)}')


def cell_to_xy(cell: tuple[int, int]) -> tuple[float, float]:
    """Return the centre (x, y) of a cell."""
    return float(cell[1]), -float(cell[0])


def xy_to_cell(x: float, y: float) -> tuple[int, int]:
    """Return the cell a position lies in."""
    return int(round(-y)), int(round(x))


class PyBulletGrid:
    """The grid robot world on a caller-owned PyBullet client (``World`` protocol).

    Rewards follow the maze rules (``maze.MazeParams``): -1 per step taken from a safe cell, -5
    from an unsafe one, +1000 on reaching the goal, -1000 on leaving the grid (both end the
    episode). Truncation at a step limit belongs to the env or the bridge.
    """

    state_dim = 2
    n_actions = 4
    stop_action = maze.STAY
    actions = maze.ACTIONS

    def __init__(self, client: Any, layout: maze.MazeLayout | str = 'open',
                 params: GridParams | None = None,
                 rules: maze.MazeParams | None = None) -> None:
        """Bind to a physics client and a layout (a ``MazeLayout``, a name or a path)."""
        self.p = client
        # BulletClient binds a function on every attribute access; bind the hot ones once.
        self._joint_states = client.getJointStates
        self._motors = client.setJointMotorControlArray
        self._step_sim = client.stepSimulation
        self._velocity_control = client.VELOCITY_CONTROL
        self.layout = layout if isinstance(layout, maze.MazeLayout) else maze.load_layout(layout)
        self.params = params or GridParams()
        self.rules = rules or maze.MazeParams()
        self.dt = 1.0 / self.params.physics_hz
        self.rng = np.random.default_rng()
        self.body = -1
        self.walls: list[int] = []
        self.steps = 0
        self.physics_steps = 0
        self._time = 0.0
        self._built = False

    # --- scene ---------------------------------------------------------------------------

    def _build(self) -> None:
        p, pr = self.p, self.params
        p.resetSimulation()
        p.setGravity(0.0, 0.0, -9.81)
        p.setTimeStep(self.dt)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        half_t = pr.wall_thickness / 2.0
        self.walls = []
        extents, centres = [], []
        for a, b in self.layout.wall_segments():
            (xa, ya), (xb, yb) = cell_to_xy(a), cell_to_xy(b)
            extents.append([half_t, 0.5 + half_t, 0.5] if a[0] == b[0]
                           else [0.5 + half_t, half_t, 0.5])
            centres.append([(xa + xb) / 2, (ya + yb) / 2, 0.0])
        # Static bodies of up to 16 wall boxes each (PyBullet's compound limit): the broadphase
        # sees a few objects and each compound's own tree finds the boxes near the robot.
        for i in range(0, len(extents), _COMPOUND_MAX):
            part = slice(i, i + _COMPOUND_MAX)
            shape = p.createCollisionShapeArray([p.GEOM_BOX] * len(extents[part]),
                                                halfExtents=extents[part],
                                                collisionFramePositions=centres[part])
            self.walls.append(p.createMultiBody(0.0, shape, -1, [0.0, 0.0, 0.5],
                                                useMaximalCoordinates=True))
        block = p.createCollisionShape(p.GEOM_BOX,
                                       halfExtents=[pr.half_size, pr.half_size, 0.25])
        zero, ident = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
        self.body = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
            basePosition=[0.0, 0.0, 0.5],
            linkMasses=[1e-3, pr.mass], linkCollisionShapeIndices=[-1, block],
            linkVisualShapeIndices=[-1, -1], linkPositions=[zero, zero],
            linkOrientations=[ident, ident], linkInertialFramePositions=[zero, zero],
            linkInertialFrameOrientations=[ident, ident], linkParentIndices=[0, 1],
            linkJointTypes=[p.JOINT_PRISMATIC, p.JOINT_PRISMATIC],
            linkJointAxis=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        for link in (-1, _X, _Y):
            p.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0, restitution=0.0, lateralFriction=0.0)
        p.changeDynamics(self.body, _X, localInertiaDiagonal=[1e-6] * 3)
        for wall in self.walls:
            p.changeDynamics(wall, -1, restitution=0.0, lateralFriction=0.0)
        self._built = True

    # --- World protocol ------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> FloatArray:
        """Start an episode in a cell drawn uniformly from the safe square (goal excluded).

        ``options={'cell': (row, col)}`` starts in a given cell instead.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        opts = dict(options or {})
        unknown = set(opts) - {'cell'}
        if unknown:
            raise InvalidInputError(f'unknown grid reset options {sorted(unknown)}')
        cell = maze.start_state(self.layout, self.rng)
        if 'cell' in opts:
            try:
                row, col = (int(v) for v in opts['cell'])
            except (TypeError, ValueError):
                raise InvalidInputError(f'start cell must be (row, col), got '
                                        f'{opts["cell"]!r}') from None
            cell = (row, col)
        self._build()
        self._place(cell)
        self.steps = 0
        return self.state()

    def step(self, action: int) -> StepResult:
        """Drive one cell in direction ``action`` (N S E W = 0..3; -1 stays) under physics."""
        try:
            a = int(action)
        except (TypeError, ValueError):
            raise InvalidInputError(f'grid action must be 0..3 or -1, got {action!r}') from None
        if a != action or not -1 <= a < 4:
            raise InvalidInputError(f'grid action must be 0..3 or -1, got {action!r}')
        start = self.cell()
        used = self.physics_steps
        reward = (self.rules.safe_step_reward if self.layout.is_safe(start)
                  else self.rules.unsafe_step_reward)
        if a != maze.STAY:
            dr, dc = maze.MOVES[a]
            if not self._drive(cell_to_xy((start[0] + dr, start[1] + dc)), self.params.move_time):
                self._drive(cell_to_xy(self.cell()), self.params.settle_time)
        else:
            self._drive(cell_to_xy(start), self.params.settle_time)
        self.steps += 1
        self._time += max(self.params.control_period, (self.physics_steps - used) * self.dt)
        state = self.state()
        outcome = self._outcome()
        if outcome == maze.OUTCOME_GOAL:
            reward = self.rules.goal_reward
        elif outcome == maze.OUTCOME_ILLEGITIMATE:
            reward = self.rules.illegitimate_reward
        return StepResult(state, reward, outcome is not None, outcome)

    def state(self) -> FloatArray:
        """Return ``[row, col]`` of the cell the block is in, read from its pose."""
        return np.array(self.cell(), dtype=np.float64)

    @property
    def sim_time(self) -> float:
        """Simulated seconds since creation: a control period per action, plus pushes."""
        return self._time

    def status(self) -> tuple[str | None, float]:
        """``goal`` (+1000) or ``illegitimate`` (-1000) for the current cell, else (None, 0)."""
        outcome = self._outcome()
        if outcome == maze.OUTCOME_GOAL:
            return outcome, self.rules.goal_reward
        if outcome == maze.OUTCOME_ILLEGITIMATE:
            return outcome, self.rules.illegitimate_reward
        return None, 0.0

    def perturb(self, rng: np.random.Generator,
                spec: dict[str, Any] | None = None) -> Perturbation:
        """Push k cells (1..perturb_max) in a uniformly chosen direction, as ``perturb_kind``.

        ``spec`` may fix ``direction`` (0..3), ``cells`` (>= 1) and ``kind``; the rest is drawn.
        """
        spec = dict(spec or {})
        unknown = set(spec) - {'direction', 'cells', 'kind'}
        if unknown:
            raise InvalidInputError(f'unknown grid perturbation fields {sorted(unknown)}')
        direction = int(rng.integers(0, 4))
        cells = int(rng.integers(1, self.params.perturb_max + 1))
        direction = int(spec.get('direction', direction))
        cells = int(spec.get('cells', cells))
        return self.push(direction, cells, str(spec.get('kind', self.params.perturb_kind)))

    def close(self) -> None:
        """Remove the bodies; the client stays open for its owner."""
        if self._built:
            self.p.resetSimulation()
            self._built = False
            self.body, self.walls = -1, []

    # --- perturbations -------------------------------------------------------------------

    def push(self, direction: int, cells: int, kind: str = 'impulse') -> Perturbation:
        """Push the robot ``cells`` cells in ``direction`` (N S E W = 0..3).

        ``impulse``: a velocity kick v0 = sqrt(2 a k) against the friction deceleration a, so
        the block slides k cells on open ground (a wall stops it sooner), then settles on the
        nearest centre. ``displacement``: it is set down k cells away, over any wall.
        """
        if not 0 <= direction < 4 or cells < 0 or kind not in PERTURB_KINDS:
            raise InvalidInputError(
                f'bad push: direction {direction!r}, cells {cells!r}, kind {kind!r}')
        before = self.state()
        used = self.physics_steps
        dr, dc = maze.MOVES[direction]
        ux, uy = float(dc), -float(dr)
        if kind == 'displacement':
            r, c = self.cell()
            self._place((r + cells * dr, c + cells * dc))
            magnitude: tuple[float, ...] = (float(cells * dr), float(cells * dc))
        else:
            decel = self.params.friction_force / self.params.mass
            # The first physics step sees the kick before friction acts on it.
            speed = math.sqrt(2.0 * decel * cells) + 0.5 * decel * self.dt
            for joint, u in ((_X, ux), (_Y, uy)):
                q = self.p.getJointState(self.body, joint)[0]
                self.p.resetJointState(self.body, joint, q, speed * u)
            self._slide(cells / max(speed, 1e-9) * 2.0 + 0.5)
            self._drive(cell_to_xy(self.cell()), self.params.settle_time)
            magnitude = (self.params.mass * speed * ux, self.params.mass * speed * uy)
        self._time += (self.physics_steps - used) * self.dt
        return Perturbation(kind, before, self.state(), magnitude)

    # --- internals -----------------------------------------------------------------------

    def cell(self) -> tuple[int, int]:
        """Return the (row, col) the block is in."""
        (x, _), (y, _) = (s[:2] for s in self._joint_states(self.body, [_X, _Y]))
        if not (math.isfinite(x) and math.isfinite(y)):
            raise WorldError(f'grid robot pose became non-finite: {(x, y)}')
        return xy_to_cell(x, y)

    def _place(self, cell: tuple[int, int]) -> None:
        x, y = cell_to_xy(cell)
        self.p.resetJointState(self.body, _X, x, 0.0)
        self.p.resetJointState(self.body, _Y, y, 0.0)

    def _drive(self, target: tuple[float, float], budget: float) -> bool:
        """P-drive to ``target``; return whether it arrived (within tolerance, at rest)."""
        pr = self.params
        tx, ty = target
        for _ in range(max(1, int(round(budget / self.dt)))):
            (x, vx), (y, vy) = (s[:2] for s in self._joint_states(self.body, [_X, _Y]))
            ex, ey = tx - x, ty - y
            if max(abs(ex), abs(ey)) < pr.tolerance and max(abs(vx), abs(vy)) < 0.02:
                break
            cmd = [max(-pr.max_speed, min(pr.max_speed, pr.gain * e)) for e in (ex, ey)]
            self._motors(self.body, [_X, _Y], self._velocity_control,
                                        targetVelocities=cmd, forces=[pr.max_force] * 2)
            self._step_sim()
            self.physics_steps += 1
        (x, vx), (y, vy) = (s[:2] for s in self._joint_states(self.body, [_X, _Y]))
        return max(abs(tx - x), abs(ty - y)) < pr.tolerance * 2

    def _slide(self, budget: float) -> None:
        """Let the block coast under friction (a zero-velocity motor) until it stops."""
        for _ in range(max(1, int(round(budget / self.dt)))):
            self._motors(self.body, [_X, _Y], self._velocity_control,
                                        targetVelocities=[0.0, 0.0],
                                        forces=[self.params.friction_force] * 2)
            self._step_sim()
            self.physics_steps += 1
            (_, vx), (_, vy) = (s[:2] for s in self._joint_states(self.body, [_X, _Y]))
            if abs(vx) < 1e-3 and abs(vy) < 1e-3:
                break

    def _outcome(self) -> str | None:
        cell = self.cell()
        if not self.layout.in_grid(cell):
            return maze.OUTCOME_ILLEGITIMATE
        if cell == self.layout.goal:
            return maze.OUTCOME_GOAL
        return None
