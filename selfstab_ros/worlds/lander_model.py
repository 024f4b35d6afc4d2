"""Pure lander arithmetic: Gymnasium LunarLander constants, state scaling, engines, reward.

No PyBullet here, so the scaling and the reward are tested on their own. Constants and formulas
follow Gymnasium's ``lunar_lander.py`` (v3): the same frame rate, scale, engine powers, state
scaling and reward shaping, so scores are comparable in spirit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, InvalidInputError

FloatArray = NDArray[np.float64]

FPS = 50.0
SCALE = 30.0
MAIN_ENGINE_POWER = 13.0
SIDE_ENGINE_POWER = 0.6
INITIAL_RANDOM = 1000.0
SIDE_ENGINE_HEIGHT = 14.0
SIDE_ENGINE_AWAY = 12.0
MAIN_ENGINE_Y_LOCATION = 4.0
VIEWPORT_W = 600.0
VIEWPORT_H = 400.0
#: Half the visible width and height in metres: the divisors of the x and y state scaling.
HALF_W = VIEWPORT_W / SCALE / 2.0
HALF_H = VIEWPORT_H / SCALE / 2.0
#: Gymnasium's lander hull (pixels, origin at the hull's reference point) and its density.
LANDER_POLY = ((-14.0, 17.0), (-17.0, 0.0), (-17.0, -10.0), (17.0, -10.0), (17.0, 0.0),
               (14.0, 17.0))
LANDER_DENSITY = 5.0
#: Gymnasium's leg box half-extents (pixels) and density.
LEG_W, LEG_H = 2.0, 8.0
LEG_DENSITY = 1.0

ACTIONS = ('noop', 'left', 'main', 'right')
NOOP, LEFT, MAIN, RIGHT = 0, 1, 2, 3
STATE_NAMES = ('x', 'y', 'vx', 'vy', 'angle', 'angular_velocity', 'leg1', 'leg2')
#: Gymnasium LunarLander-v3 observation bounds.
OBS_LOW = np.array([-2.5, -2.5, -10.0, -10.0, -2 * math.pi, -10.0, 0.0, 0.0])
OBS_HIGH = np.array([2.5, 2.5, 10.0, 10.0, 2 * math.pi, 10.0, 1.0, 1.0])


@dataclass(frozen=True)
class PolygonMass:
    """Mass properties of a planar polygon of uniform density.

    Attributes:
        area: m^2.
        centroid: (x, y) in the polygon's coordinates.
        inertia: second moment of mass about the centroid, per unit density (kg m^2 / density).

    """

    area: float
    centroid: tuple[float, float]
    inertia: float


def polygon_mass(vertices: tuple[tuple[float, float], ...]) -> PolygonMass:
    """Area, centroid and polar moment about the centroid of a simple polygon (shoelace)."""
    pts = np.asarray(vertices, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 2:
        raise ConfigError(f'a polygon needs at least 3 (x, y) vertices, got {vertices!r}')
    x, y = pts[:, 0], pts[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = 0.5 * float(cross.sum())
    if abs(area) < 1e-12:
        raise ConfigError('polygon has zero area')
    cx = float(((x + x1) * cross).sum()) / (6.0 * area)
    cy = float(((y + y1) * cross).sum()) / (6.0 * area)
    polar = float(((x * x + x * x1 + x1 * x1 + y * y + y * y1 + y1 * y1) * cross).sum()) / 12.0
    inertia = abs(polar) - abs(area) * (cx * cx + cy * cy)
    return PolygonMass(abs(area), (cx, cy), inertia)


def scale_state(x: float, height: float, vx: float, vy: float, angle: float,
                angular_velocity: float, leg1: bool, leg2: bool) -> FloatArray:
    """Return Gymnasium's 8-tuple from physical values.

    ``x`` is metres from the pad centre, ``height`` metres of the centre of mass above its
    resting height on the pad, velocities in m/s and rad/s, angle in radians (counter-clockwise
    positive). The divisors are Gymnasium's: x / (W/2), y / (H/2), v * (W/2 or H/2) / FPS,
    20 omega / FPS.
    """
    return np.array([
        x / HALF_W,
        height / HALF_H,
        vx * HALF_W / FPS,
        vy * HALF_H / FPS,
        angle,
        20.0 * angular_velocity / FPS,
        1.0 if leg1 else 0.0,
        1.0 if leg2 else 0.0,
    ], dtype=np.float64)


def shaping(state: FloatArray) -> float:
    """LunarLander-v3 potential: closeness to the pad, slowness, uprightness, leg contacts."""
    s = state
    return float(-100.0 * math.hypot(s[0], s[1]) - 100.0 * math.hypot(s[2], s[3])
                 - 100.0 * abs(s[4]) + 10.0 * s[6] + 10.0 * s[7])


def step_reward(prev_shaping: float | None, state: FloatArray, main_power: float,
                side_power: float, outcome: str | None) -> tuple[float, float]:
    """Return (reward, new shaping) of one step, exactly LunarLander-v3's formula.

    reward = shaping(s') - shaping(s) - 0.3 main - 0.03 side; a crash or leaving the screen
    (|x| >= 1) sets it to -100, coming to rest (``landed``) to +100.
    """
    new = shaping(state)
    reward = 0.0 if prev_shaping is None else new - prev_shaping
    reward -= main_power * 0.30
    reward -= side_power * 0.03
    if outcome in ('crash', 'illegitimate'):
        reward = -100.0
    elif outcome == 'landed':
        reward = 100.0
    return reward, new


@dataclass(frozen=True)
class EngineImpulse:
    """One engine firing in the body frame (e: body right, u: body up).

    Attributes:
        impulse: (J_e, J_u) in N s, acting on the lander for one control step.
        point: (r_e, r_u) in metres from the centre of mass, where it acts.
        main_power: 1.0 when the main engine fired (for the reward's fuel cost).
        side_power: 1.0 when a side engine fired.

    """

    impulse: tuple[float, float]
    point: tuple[float, float]
    main_power: float
    side_power: float


def engine_impulse(action: int, dispersion: tuple[float, float]) -> EngineImpulse | None:
    """Return the engine impulse of a discrete action (None for noop), as Gymnasium applies it.

    ``dispersion`` is Gymnasium's per-firing noise, two draws of U(-1, 1) / SCALE. The main
    engine pushes along the body's up axis from 4 px below the centre (its strength varies by
    the dispersion, as in Gymnasium); a side engine (``left`` = 1, ``right`` = 3) pushes
    sideways from 12 px out and 14 px up, so ``left`` moves the lander to -x and turns it
    counter-clockwise, ``right`` the opposite.
    """
    d0, d1 = dispersion
    if action == MAIN:
        a = MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * d0
        return EngineImpulse((MAIN_ENGINE_POWER * d1, MAIN_ENGINE_POWER * a), (-d1, -a),
                             1.0, 0.0)
    if action in (LEFT, RIGHT):
        direction = action - 2
        c = 3.0 * d1 + direction * SIDE_ENGINE_AWAY / SCALE
        return EngineImpulse((SIDE_ENGINE_POWER * c, SIDE_ENGINE_POWER * d0),
                             (-c, -d0 + SIDE_ENGINE_HEIGHT / SCALE), 0.0, 1.0)
    if action == NOOP:
        return None
    raise InvalidInputError(f'lander action must be 0..3, got {action!r}')
