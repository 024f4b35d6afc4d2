"""The lander: a planar PyBullet rigid body with three engines, two legs and a pad.

The hull and the legs are one multibody constrained to the x-z plane by two prismatic joints
(x, height) and a revolute joint (angle, counter-clockwise positive, axis -y), so the planar
state is read straight from the joint states. The engines are external forces applied over the
control step (``engine_impulse`` / step period, at the engine's point in the body frame), so
their impulse per step equals Gymnasium's. Gravity -10 m/s^2, 50 control steps per second,
each integrated in ``substeps`` physics steps. The ground is flat, its top at z = 0; the pad is
a static slab at the origin, |x| <= ``pad_half_width``, flush with the ground.

Episode end: ``crash`` when the hull touches the ground, ``illegitimate`` when |x_state| >= 1
(Gymnasium's "left the screen"), ``landed`` when the lander has come to rest (Gymnasium: the
Box2D body falls asleep; here speed below ``rest_speed`` and turn rate below ``rest_turn``
for ``rest_steps`` steps without firing). Truncation at a step limit belongs to the env.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.worlds import lander_model as lm
from sim_bridge.worlds.base import FloatArray, Perturbation, StepResult

_SLIDER_X, _SLIDER_Z, _HULL, _LEG1, _LEG2 = range(5)
_LEGS = [_LEG1, _LEG2]


@dataclass(frozen=True)
class LanderParams:
    """Physical parameters of the lander world (defaults: Gymnasium LunarLander-v3's).

    Attributes:
        gravity: m/s^2, negative is down.
        substeps: physics steps per control step (1/50 s).
        start_height: metres of the centre of mass above the pad at the start (Gymnasium
            starts at the top of the screen, 10 m above the pad).
        initial_random: the random initial push, N for one step (Gymnasium's 1000).
        pad_half_width: metres; Gymnasium's pad spans 4 m.
        leg_tilt: radians each leg splays outward.
        leg_clearance: metres the feet reach below the hull, legs extended.
        leg_travel: metres each telescopic leg can compress (more than the clearance, so a
            hard landing bottoms out the legs and the hull hits the ground: a crash).
        leg_preload, leg_stiffness, leg_damping: the leg spring, N + N/m x + N s/m v, like
            Gymnasium's spring-loaded leg joints.
        friction: lateral friction of the lander's parts against the ground.
        rest_speed: m/s, below which the lander counts as at rest.
        rest_turn: rad/s, below which the lander counts as at rest.
        rest_steps: control steps at rest, both legs down, no engine, to count as ``landed``.
        shove_impulse: (low, high) N s magnitude of a random shove's lateral impulse.
        gust_force: (low, high) N magnitude of a random gust's lateral force.
        gust_steps: (low, high) control steps a random gust blows.
        gust_probability: share of random perturbations that are gusts rather than shoves.

    """

    gravity: float = -10.0
    substeps: int = 4
    start_height: float = 9.4
    initial_random: float = lm.INITIAL_RANDOM
    pad_half_width: float = 2.0
    leg_tilt: float = 0.4
    leg_clearance: float = 0.25
    leg_travel: float = 0.35
    leg_preload: float = 30.0
    leg_stiffness: float = 600.0
    leg_damping: float = 10.0
    friction: float = 0.5
    rest_speed: float = 0.02
    rest_turn: float = 0.035
    rest_steps: int = 25
    shove_impulse: tuple[float, float] = (3.0, 8.0)
    gust_force: tuple[float, float] = (15.0, 40.0)
    gust_steps: tuple[int, int] = (10, 30)
    gust_probability: float = 0.3

    def __post_init__(self) -> None:
        if self.substeps < 1:
            raise ConfigError(f'substeps must be >= 1, got {self.substeps}')
        if self.rest_steps < 1:
            raise ConfigError(f'rest_steps must be >= 1, got {self.rest_steps}')
        for name in ('shove_impulse', 'gust_force', 'gust_steps'):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ConfigError(f'{name} must be 0 <= low <= high, got {(lo, hi)}')
        if not 0.0 <= self.gust_probability <= 1.0:
            raise ConfigError(f'gust_probability must be in [0, 1], got {self.gust_probability}')


@dataclass(frozen=True)
class LanderGeometry:
    """The lander's masses and shape, from Gymnasium's polygon and the parameters (pure)."""

    hull: Any  # lander_model.polygon_mass of the hull: area, centroid, inertia
    hull_mass: float
    leg_half: tuple[float, float]
    leg_mass: float
    mass: float
    #: the feet's lowest corner below the centre of mass, with the lander upright
    rest_height: float
    leg_center: tuple[float, float]  # x (outward) and z of each leg's centre
    inertia: float

    @classmethod
    def of(cls, params: LanderParams) -> LanderGeometry:
        """Compute the geometry of a lander with these parameters."""
        hull = lm.polygon_mass(tuple((x / lm.SCALE, y / lm.SCALE) for x, y in lm.LANDER_POLY))
        hull_mass = hull.area * lm.LANDER_DENSITY
        leg_half = (lm.LEG_W / lm.SCALE, lm.LEG_H / lm.SCALE)
        leg_mass = 4.0 * leg_half[0] * leg_half[1] * lm.LEG_DENSITY
        hull_bottom = min(y / lm.SCALE for _, y in lm.LANDER_POLY) - hull.centroid[1]
        tilt = params.leg_tilt
        rest_height = -hull_bottom + params.leg_clearance
        reach = leg_half[1] * math.cos(tilt) + leg_half[0] * math.sin(tilt)
        leg_z = -rest_height + reach
        hull_half_w = max(abs(x) for x, _ in lm.LANDER_POLY) / lm.SCALE
        leg_x = hull_half_w - leg_half[1] * math.sin(tilt)
        inertia = hull.inertia * lm.LANDER_DENSITY + 2.0 * leg_mass * (
            (4.0 * (leg_half[0] ** 2 + leg_half[1] ** 2)) / 12.0 + leg_x ** 2 + leg_z ** 2)
        return cls(hull, hull_mass, leg_half, leg_mass, hull_mass + 2.0 * leg_mass, rest_height,
                   (leg_x, leg_z), inertia)


def build_scene(p: Any, g: LanderGeometry, params: LanderParams,
                dt: float) -> tuple[int, int, int]:
    """Rebuild the client's scene: ground, pad and the lander; return their body ids."""
    p.resetSimulation()
    p.setGravity(0.0, 0.0, params.gravity)
    p.setTimeStep(dt / params.substeps)
    p.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
    ground_shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[100.0, 2.0, 1.0])
    ground = p.createMultiBody(0.0, ground_shape, -1, [0.0, 0.0, -1.0])
    pad_shape = p.createCollisionShape(
        p.GEOM_BOX, halfExtents=[params.pad_half_width, 2.0, 0.05])
    pad = p.createMultiBody(0.0, pad_shape, -1, [0.0, 0.0, -0.05])
    cx, cy = g.hull.centroid
    hull_vertices = [[x / lm.SCALE - cx, s, y / lm.SCALE - cy]
                     for x, y in lm.LANDER_POLY for s in (-0.5, 0.5)]
    hull_shape = p.createCollisionShape(p.GEOM_MESH, vertices=hull_vertices)
    leg_shape = p.createCollisionShape(
        p.GEOM_BOX, halfExtents=[g.leg_half[0], 0.5, g.leg_half[1]])
    tilt = params.leg_tilt
    zero, ident = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
    body = p.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
        basePosition=zero,
        linkMasses=[1e-3, 1e-3, g.hull_mass, g.leg_mass, g.leg_mass],
        linkCollisionShapeIndices=[-1, -1, hull_shape, leg_shape, leg_shape],
        linkVisualShapeIndices=[-1] * 5,
        linkPositions=[zero, zero, zero, [-g.leg_center[0], 0.0, g.leg_center[1]],
                       [g.leg_center[0], 0.0, g.leg_center[1]]],
        linkOrientations=[ident, ident, ident,
                          p.getQuaternionFromEuler([0.0, tilt, 0.0]),
                          p.getQuaternionFromEuler([0.0, -tilt, 0.0])],
        linkInertialFramePositions=[zero] * 5,
        linkInertialFrameOrientations=[ident] * 5,
        linkParentIndices=[0, 1, 2, 3, 3],
        linkJointTypes=[p.JOINT_PRISMATIC] * 2 + [p.JOINT_REVOLUTE]
        + [p.JOINT_PRISMATIC] * 2,
        linkJointAxis=[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0],
                       [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    p.setJointMotorControlArray(body, list(range(5)), p.VELOCITY_CONTROL,
                                forces=[0.0] * 5)
    for leg in _LEGS:
        p.changeDynamics(body, leg, jointLowerLimit=0.0,
                         jointUpperLimit=params.leg_travel)
    tiny = 1e-6
    for link in (-1, _SLIDER_X, _SLIDER_Z, _HULL, _LEG1, _LEG2):
        p.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0,
                         jointDamping=0.0, lateralFriction=params.friction,
                         restitution=0.0)
    for link in (_SLIDER_X, _SLIDER_Z):
        p.changeDynamics(body, link, localInertiaDiagonal=[tiny, tiny, tiny])
    hull_i = g.hull.inertia * lm.LANDER_DENSITY
    p.changeDynamics(body, _HULL, localInertiaDiagonal=[hull_i, hull_i, hull_i])
    for static in (ground, pad):
        p.changeDynamics(static, -1, lateralFriction=1.0, restitution=0.0)
    return body, ground, pad


class PyBulletLander:
    """The lander world on a caller-owned PyBullet client (``World`` protocol).

    The world owns the client's contents: ``reset`` rebuilds the scene
    (``resetSimulation``), so the same seed gives the same trajectory whatever ran before.
    """

    state_dim = 8
    n_actions = 4
    stop_action = lm.NOOP
    actions = lm.ACTIONS

    def __init__(self, client: Any, params: LanderParams | None = None) -> None:
        """Bind to a physics client (see ``sim_bridge.worlds.bullet.direct_client``)."""
        self.p = client
        # BulletClient binds a function on every attribute access; bind the hot ones once.
        self._joint_states = client.getJointStates
        self._motors = client.setJointMotorControlArray
        self._step_sim = client.stepSimulation
        self._force = client.applyExternalForce
        self._contact_points = client.getContactPoints
        self._torque_control, self._link_frame = client.TORQUE_CONTROL, client.LINK_FRAME
        self.params = params or LanderParams()
        self.dt = 1.0 / lm.FPS
        g = self.geometry = LanderGeometry.of(self.params)
        self.hull_mass, self.leg_half, self.leg_mass = g.hull_mass, g.leg_half, g.leg_mass
        self.mass, self.inertia, self.rest_height = g.mass, g.inertia, g.rest_height
        self.rng = np.random.default_rng()
        self.body = -1
        self.ground = -1
        self.pad = -1
        self.steps = 0
        self.physics_steps = 0
        self._hull_contact = False
        self._prev_shaping: float | None = None
        self._rest_count = 0
        self._gust: tuple[float, int] = (0.0, 0)
        self._state = np.zeros(8)

    # --- scene ---------------------------------------------------------------------------

    def _build(self) -> None:
        self.body, self.ground, self.pad = build_scene(self.p, self.geometry, self.params,
                                                       self.dt)

    # --- World protocol ------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> FloatArray:
        """Start an episode at the top of the screen with Gymnasium's random initial push.

        ``options`` may override the start: ``x`` and ``height`` (metres, of the centre of mass
        above the pad), ``vx``, ``vy`` (m/s), ``angle`` (rad), ``angular_velocity`` (rad/s); any
        velocity given replaces the random push. Like Gymnasium, reset takes one noop step.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        opts = dict(options or {})
        unknown = set(opts) - {'x', 'height', 'vx', 'vy', 'angle', 'angular_velocity'}
        if unknown:
            raise InvalidInputError(f'unknown lander reset options {sorted(unknown)}')
        self._build()
        push = self.params.initial_random * self.dt / self.mass
        vx0, vy0 = (float(v) for v in self.rng.uniform(-push, push, size=2))
        x = float(opts.get('x', 0.0))
        z = self.rest_height + float(opts.get('height', self.params.start_height))
        vx = float(opts.get('vx', vx0))
        vy = float(opts.get('vy', vy0))
        angle = float(opts.get('angle', 0.0))
        omega = float(opts.get('angular_velocity', 0.0))
        for joint, q, qd in ((_SLIDER_X, x, vx), (_SLIDER_Z, z, vy), (_HULL, angle, omega)):
            if not (math.isfinite(q) and math.isfinite(qd)):
                raise InvalidInputError(f'non-finite lander reset option: {opts!r}')
            self.p.resetJointState(self.body, joint, q, qd)
        self.steps = 0
        self._rest_count = 0
        self._gust = (0.0, 0)
        self._prev_shaping = None
        self._state = self._read_state()
        self._physics_step(lm.NOOP)
        self._prev_shaping = lm.shaping(self._state)
        self.steps = 0
        return self._state.copy()

    def step(self, action: int) -> StepResult:
        """Fire the chosen engine for one control step (1/50 s) under physics."""
        try:
            a = int(action)
        except (TypeError, ValueError):
            raise InvalidInputError(f'lander action must be 0..3, got {action!r}') from None
        if a != action or not 0 <= a < self.n_actions:
            raise InvalidInputError(f'lander action must be 0..3, got {action!r}')
        engine = self._physics_step(a)
        self.steps += 1
        outcome = self._outcome(engine)
        main = engine.main_power if engine else 0.0
        side = engine.side_power if engine else 0.0
        reward, self._prev_shaping = lm.step_reward(self._prev_shaping, self._state, main, side,
                                                    outcome)
        return StepResult(self._state.copy(), reward, outcome is not None, outcome)

    def state(self) -> FloatArray:
        """Return the 8-tuple ``[x, y, vx, vy, angle, angular_velocity, leg1, leg2]``."""
        return self._state.copy()

    @property
    def sim_time(self) -> float:
        """Simulated seconds since the world was created."""
        return self.physics_steps * self.dt / self.params.substeps

    def status(self) -> tuple[str | None, float]:
        """``crash`` or ``illegitimate`` (-100 each) for the current state, else (None, 0)."""
        if self._hull_contact:
            return 'crash', -100.0
        if abs(self._state[0]) >= 1.0:
            return 'illegitimate', -100.0
        return None, 0.0

    def perturb(self, rng: np.random.Generator,
                spec: dict[str, Any] | None = None) -> Perturbation:
        """A random shove (lateral impulse) or, with ``gust_probability``, a lateral gust.

        ``spec`` may fix the kind (``shove`` or ``gust``), a shove's ``impulse`` (N s, lateral,
        signed) and ``angular`` impulse, a gust's ``force`` (N, signed) and ``steps``.
        """
        spec = dict(spec or {})
        unknown = set(spec) - {'kind', 'impulse', 'angular', 'force', 'steps'}
        if unknown:
            raise InvalidInputError(f'unknown lander perturbation fields {sorted(unknown)}')
        sign = 1.0 if rng.random() < 0.5 else -1.0
        gust = rng.random() < self.params.gust_probability
        kind = str(spec.get('kind', 'gust' if gust else 'shove'))
        if kind == 'gust':
            lo, hi = self.params.gust_steps
            force = float(spec.get('force', sign * float(rng.uniform(*self.params.gust_force))))
            return self.gust(force, int(spec.get('steps', int(rng.integers(lo, hi + 1)))))
        if kind != 'shove':
            raise InvalidInputError(f'lander perturbation kind must be shove or gust: {kind!r}')
        impulse = float(spec.get('impulse',
                                 sign * float(rng.uniform(*self.params.shove_impulse))))
        return self.shove((impulse, 0.0), float(spec.get('angular', 0.0)))

    def close(self) -> None:
        """Remove the bodies; the client stays open for its owner."""
        if self.body >= 0:
            self.p.resetSimulation()
            self.body = self.ground = self.pad = -1

    # --- perturbations -------------------------------------------------------------------

    def shove(self, impulse: tuple[float, float], angular: float = 0.0) -> Perturbation:
        """Apply an instantaneous impulse (N s, world x and up) and angular impulse (N m s).

        A rigid body's response to an impulse J is a jump of J / m in velocity and L / I in
        turn rate; the joint velocities are set accordingly.
        """
        jx, jz = (float(v) for v in impulse)
        if not all(math.isfinite(v) for v in (jx, jz, angular)):
            raise InvalidInputError(f'non-finite shove {impulse!r}, {angular!r}')
        before = self._state.copy()
        p = self.p
        for joint, delta in ((_SLIDER_X, jx / self.mass), (_SLIDER_Z, jz / self.mass),
                             (_HULL, float(angular) / self.inertia)):
            q, qd = p.getJointState(self.body, joint)[:2]
            p.resetJointState(self.body, joint, q, qd + delta)
        self._rest_count = 0
        self._state = self._read_state()
        return Perturbation('shove', before, self._state.copy(), (jx, jz, float(angular)))

    def gust(self, force: float, steps: int) -> Perturbation:
        """Blow a lateral force (N, world x) on the centre of mass for the next ``steps`` steps."""
        if not math.isfinite(force) or steps < 0:
            raise InvalidInputError(f'bad gust: force {force!r}, steps {steps!r}')
        self._gust = (float(force), int(steps))
        before = self._state.copy()
        return Perturbation('gust', before, before.copy(), (float(force), float(steps)))

    # --- internals -----------------------------------------------------------------------

    def _physics_step(self, action: int) -> lm.EngineImpulse | None:
        engine = None
        if action != lm.NOOP:
            dispersion = tuple(float(v) for v in self.rng.uniform(-1.0, 1.0, 2) / lm.SCALE)
            engine = lm.engine_impulse(action, (dispersion[0], dispersion[1]))
        gust, left = self._gust
        angle = float(self._state[4])
        for _ in range(self.params.substeps):
            if engine is not None:
                je, ju = engine.impulse
                re, ru = engine.point
                self._force(self.body, _HULL, [je / self.dt, 0.0, ju / self.dt],
                            [re, 0.0, ru], self._link_frame)
            if left > 0:
                self._force(
                    self.body, _HULL, [gust * math.cos(angle), 0.0, -gust * math.sin(angle)],
                    [0.0, 0.0, 0.0], self._link_frame)
            self._leg_springs()
            self._step_sim()
            self.physics_steps += 1
        if left > 0:
            self._gust = (gust, left - 1)
        self._state = self._read_state()
        return engine

    def _leg_springs(self) -> None:
        pr = self.params
        forces = [-(pr.leg_preload + pr.leg_stiffness * q + pr.leg_damping * qd)
                  for q, qd, *_ in self._joint_states(self.body, _LEGS)]
        self._motors(self.body, _LEGS, self._torque_control, forces=forces)

    def _contacts(self) -> set[int]:
        links: set[int] = set()
        for other in (self.ground, self.pad):
            for c in self._contact_points(bodyA=self.body, bodyB=other):
                links.add(int(c[3]))
        return links

    def _read_state(self) -> FloatArray:
        (x, vx), (z, vz), (angle, omega) = (
            s[:2] for s in self._joint_states(self.body, [_SLIDER_X, _SLIDER_Z, _HULL]))
        touching = self._contacts()
        self._hull_contact = _HULL in touching
        return lm.scale_state(x, z - self.rest_height, vx, vz, angle, omega,
                              _LEG1 in touching, _LEG2 in touching)

    def _outcome(self, engine: lm.EngineImpulse | None) -> str | None:
        s = self._state
        if self._hull_contact:
            return 'crash'
        if abs(s[0]) >= 1.0:
            return 'illegitimate'
        (_, vx), (_, vz), (_, omega) = (
            st[:2] for st in self._joint_states(self.body, [_SLIDER_X, _SLIDER_Z, _HULL]))
        resting = (engine is None and s[6] > 0 and s[7] > 0 and math.hypot(vx, vz)
                   < self.params.rest_speed and abs(omega) < self.params.rest_turn)
        self._rest_count = self._rest_count + 1 if resting else 0
        if self._rest_count >= self.params.rest_steps:
            return 'landed'
        return None
