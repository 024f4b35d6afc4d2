"""Fixtures of the core tests: ``toy_lander``, a linear lander in the lander's observation units.

State ``x, y, vx, vy, angle, angular_velocity, leg1, leg2``; actions ``noop, left, main,
right``. Per step: gravity pulls ``vy`` down, the main engine pushes along the body's up axis,
a side engine pushes sideways and spins the body; positions and the angle integrate their
velocities. In flight every change is linear in (1, vx, vy, cos angle, sin angle,
angular_velocity): the global learned model can fit it exactly. ``dead`` engines fire nothing.
"""
import sys

import numpy as np
import pytest

from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import Omega
from selfstab_ros.core.regions import Box
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.core.visited import VisitedStates

NAMES = ('x', 'y', 'vx', 'vy', 'angle', 'angular_velocity', 'leg1', 'leg2')
ACTIONS = ('noop', 'left', 'main', 'right')
GRAVITY, MAIN, SIDE, SPIN = 0.027, 0.05, 0.01, 0.02
DX, DY, DTHETA = 0.01, 0.0225, 0.05
NOISE = 2e-4
#: Z: |x| <= 0.2 (L: |x| <= 1)
LAMBDA = 0.2


def step(state, action, dead=(), rng=None):
    """Return the next state (``dead``: actions firing nothing; ``rng``: velocity noise)."""
    x, y, vx, vy, th, om = (float(v) for v in state[:6])
    a = 0 if action in dead else int(action)
    vy -= GRAVITY
    if a == 2:
        vx -= MAIN * np.sin(th)
        vy += MAIN * np.cos(th)
    elif a in (1, 3):
        sign = 1.0 if a == 1 else -1.0
        vx += sign * SIDE * np.cos(th)
        vy += sign * SIDE * np.sin(th)
        om += sign * SPIN
    if rng is not None:
        vx, vy, om = (v + NOISE * rng.standard_normal() for v in (vx, vy, om))
    return np.array([x + DX * vx, y + DY * vy, vx, vy, th + DTHETA * om, om, 0.0, 0.0])


def random_states(rng, n):
    """States spread over the flight envelope (legs up)."""
    low = np.array([-0.9, 0.3, -1.0, -1.0, -0.5, -1.0, 0.0, 0.0])
    high = np.array([0.9, 1.3, 1.0, 0.5, 0.5, 1.0, 0.0, 0.0])
    return rng.uniform(low, high, size=(n, len(NAMES)))


def record(n=4000, seed=0, dead=()):
    """A store of one-step transitions (with noise) from random states under random actions."""
    rng = np.random.default_rng(seed)
    store = TransitionStore(len(NAMES), len(ACTIONS), capacity=n, seed=seed)
    for s, a in zip(random_states(rng, n), rng.integers(0, len(ACTIONS), n)):
        store.add(s, int(a), step(s, int(a), dead, rng))
    return store


def model(store=None):
    """A safety model of the toy: Z |x| <= LAMBDA inside L |x| <= 1, the store attached."""
    store = store if store is not None else record()
    inf = float('inf')
    dim = len(NAMES)
    legit = Box((-1.0, -0.1, *[-inf] * (dim - 2)), (1.0, 2.0, *[inf] * (dim - 2)))
    safe = Box((-LAMBDA, -0.1, *[-inf] * (dim - 2)), (LAMBDA, 2.0, *[inf] * (dim - 2)))
    metric = Metric(1.0)
    omega = Omega(ACTIONS, SignStateChanges.for_attributes(NAMES, dead_band=1e-4))
    omega.record_many(store.actions, store.next_states - store.states)
    visited = VisitedStates(dim, metric)
    return SafetyModel(ACTIONS, legit, safe, metric, omega, visited, NAMES, transitions=store)


@pytest.fixture(scope='session')
def toy_lander():
    """This module: ``step``, ``record``, ``model``, ``NAMES``, ``ACTIONS``, ``LAMBDA``."""
    return sys.modules[__name__]
