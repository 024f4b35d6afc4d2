"""The seam between the simulated worlds and everything that drives them (envs, bridge node).

A world owns its physics (one PyBullet client handle passed in) and speaks plain values:
numpy state vectors, integer actions, and small immutable result types. Two implementations:
``PyBulletGrid`` (the grid robot) and ``PyBulletLander`` (the lander).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import SelfStabError

FloatArray = NDArray[np.float64]

#: Episode outcomes, as published on the ``episodes`` topic (docs/interfaces.md).
OUTCOMES = ('goal', 'illegitimate', 'timeout', 'crash', 'landed')


class WorldError(SelfStabError):
    """The simulation cannot do what was asked (no layout, a body lost in the physics, ...)."""


@dataclass(frozen=True)
class StepResult:
    """What one control step of a world produced.

    Attributes:
        state: the state after the step.
        reward: the step's reward.
        terminated: the episode ended (goal, crash, left the legitimate region, landed).
        outcome: why it ended, one of ``OUTCOMES`` minus ``timeout``; None while it runs.

    """

    state: FloatArray
    reward: float
    terminated: bool
    outcome: str | None = None


@dataclass(frozen=True)
class Perturbation:
    """A physical perturbation that was applied to the robot.

    Attributes:
        kind: ``impulse``, ``displacement``, ``shove`` or ``gust``.
        before: the state just before it.
        after: the state just after it (for a gust: when it was applied, it acts on later
            steps too).
        magnitude: the impulse (N s), force (N) or displacement (cells) applied, as a vector.

    """

    kind: str
    before: FloatArray
    after: FloatArray
    magnitude: tuple[float, ...]


@runtime_checkable
class World(Protocol):
    """A simulated robot: reset, step one action, read its state, push it around."""

    @property
    def state_dim(self) -> int:
        """Length of the state vector."""
        ...

    @property
    def n_actions(self) -> int:
        """Number of discrete actions (indices 0..n-1)."""
        ...

    @property
    def stop_action(self) -> int:
        """The stop command (grid: -1 stay in place; lander: 0 noop)."""
        ...

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> FloatArray:
        """Start a new episode; the same seed gives the same episode."""
        ...

    def step(self, action: int) -> StepResult:
        """Apply one action for one control period under physics."""
        ...

    def state(self) -> FloatArray:
        """Return the current state, read from the simulated body."""
        ...

    @property
    def sim_time(self) -> float:
        """Simulated seconds since the world was created (monotonic across episodes)."""
        ...

    def status(self) -> tuple[str | None, float]:
        """Return (outcome, reward) of the current state without stepping.

        The outcome the state ends the episode with, None if it does not, and that outcome's
        reward; e.g. after a perturbation pushed the robot off the grid.
        """
        ...

    def perturb(self, rng: np.random.Generator,
                spec: dict[str, Any] | None = None) -> Perturbation:
        """Apply a physical perturbation; what ``spec`` leaves open is drawn from ``rng``."""
        ...

    def close(self) -> None:
        """Release the physics bodies (the client belongs to the caller)."""
        ...
