"""Omega and Psi of the lander: recorded during training, printed like the paper's Table 2.

Sigma is the paper's 2 x 8 sign classes (plus the core's ``0`` for "no attribute changed"); one
transition usually carries several labels. :class:`LanderRecorder` batches transitions per
episode into the core's ``Omega`` and keeps a subsample of visited states for Psi;
:func:`table2` prints Omega like the paper's Table 2 and :func:`physics_checks` says whether it
encodes the physics the paper reads from it.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import Omega
from selfstab_ros.core.regions import Box
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.core.visited import VisitedStates
from selfstab_ros.learning.lander_envs import ACTIONS, STATE_NAMES

FloatArray = NDArray[np.float64]

#: Paper's single-letter action names, for Table 2.
PAPER_ACTIONS = ('N', 'L', 'M', 'R')
PAPER_ATTRIBUTES = ('X', 'Y', 'V_x', 'V_y', 'theta', 'omega', 'l_1', 'l_2')


def sign_changes(dead_band: float | Sequence[float] = 1e-4,
                 step: float | Sequence[float] | None = None) -> SignStateChanges:
    """Return the lander's Sigma: ``+name``/``-name`` per attribute, then ``0``."""
    return SignStateChanges.for_attributes(STATE_NAMES, dead_band=dead_band, step=step)


class LanderRecorder:
    """Collects Omega (every transition) and a subsample of Psi (every k-th state)."""

    def __init__(self, *, dead_band: float = 1e-4, psi_every: int = 5,
                 psi_max: int = 20_000, psi_start_step: int = 0, seed: int = 0) -> None:
        """Start empty; Psi keeps a uniform reservoir sample of at most ``psi_max`` states."""
        if psi_every < 1 or psi_max < 1 or psi_start_step < 0:
            raise ConfigError('psi_every and psi_max must be >= 1, psi_start_step >= 0')
        self.dead_band = float(dead_band)
        self.omega = Omega(ACTIONS, sign_changes(dead_band))
        self.psi_every = psi_every
        self.psi_max = psi_max
        self.psi_start_step = psi_start_step
        self._rng = np.random.default_rng(seed)
        self._psi = np.zeros((psi_max, len(STATE_NAMES)))
        self._psi_n = 0
        self._psi_seen = 0
        self._abs_sum = np.zeros(len(STATE_NAMES))
        self._steps = 0
        self._actions: list[int] = []
        self._deltas: list[FloatArray] = []
        self._states: list[FloatArray] = []

    @property
    def steps(self) -> int:
        """Transitions recorded so far."""
        return self._steps

    def add(self, state: Any, action: int, next_state: Any) -> None:
        """Buffer one transition (flushed into Omega at :meth:`flush`)."""
        s = np.asarray(state, dtype=np.float64)
        self._actions.append(int(action))
        self._deltas.append(np.asarray(next_state, dtype=np.float64) - s)
        if self._steps >= self.psi_start_step and self._steps % self.psi_every == 0:
            self._states.append(s)
        self._steps += 1

    def flush(self) -> None:
        """Count the buffered transitions in Omega and sample their states into Psi."""
        if self._actions:
            deltas = np.asarray(self._deltas)
            self.omega.record_many(np.asarray(self._actions, dtype=np.int64), deltas)
            self._abs_sum += np.abs(deltas).sum(axis=0)
        for s in self._states:
            if not np.all(np.isfinite(s)):
                continue
            if self._psi_n < self.psi_max:
                self._psi[self._psi_n] = s
                self._psi_n += 1
            else:
                j = int(self._rng.integers(0, self._psi_seen + 1))
                if j < self.psi_max:
                    self._psi[j] = s
            self._psi_seen += 1
        self._actions, self._deltas, self._states = [], [], []

    def mean_abs_change(self) -> FloatArray:
        """Return the mean |Delta| per attribute over all recorded transitions."""
        n = max(1, int(self.omega.transitions.sum()))
        return self._abs_sum / n

    def model(self, legitimate: Box, metric: Metric | None = None,
              metadata: dict[str, Any] | None = None) -> SafetyModel:
        """Return the SafetyModel (Z = L: no constraint in training; the sweep sets Z).

        The classes' representative steps are the mean |Delta| per attribute, so the greedy
        strategy's ``s + sigma`` predicts a typical one-step change.
        """
        self.flush()
        step = np.maximum(self.mean_abs_change(), 1e-6)
        changes = sign_changes(self.dead_band, tuple(step.tolist()))
        omega = Omega(ACTIONS, changes)
        omega.counts = self.omega.counts.copy()
        omega.transitions = self.omega.transitions.copy()
        omega.delta_sum = self.omega.delta_sum.copy()
        omega.unclassified = self.omega.unclassified
        metric = metric or Metric(1.0)
        visited = VisitedStates(len(STATE_NAMES), metric)
        states = self._psi[:self._psi_n]
        visited.add_many(states[legitimate.contains_many(states)])
        return SafetyModel(ACTIONS, legitimate, legitimate, metric, omega, visited,
                           STATE_NAMES, dict(metadata or {}))


def table2(omega: Omega, attributes: Sequence[str] = ('x', 'y', 'vx', 'vy')) -> str:
    """Return Omega as a markdown table shaped like the paper's Table 2 (+/- per attribute).

    Each cell is the count, with P(sigma | a) in parentheses.
    """
    names = list(omega.changes.labels)
    cols: list[int] = []
    header = ['action']
    for attr in attributes:
        if f'+{attr}' not in names:
            raise ConfigError(f'unknown attribute {attr!r}; Sigma has {names}')
        paper = PAPER_ATTRIBUTES[STATE_NAMES.index(attr)] if attr in STATE_NAMES else attr
        for sign in '+-':
            cols.append(names.index(f'{sign}{attr}'))
            header.append(f'{paper} {sign}')
    header.append('transitions')
    lines = ['| ' + ' | '.join(header) + ' |', '|---' * len(header) + '|']
    probs = omega.probabilities()
    for a, name in enumerate(omega.actions):
        label = PAPER_ACTIONS[a] if len(omega.actions) == len(PAPER_ACTIONS) else name
        cells = [f'{int(omega.counts[a, j])} ({probs[a, j]:.2f})' for j in cols]
        lines.append(f'| {label} ({name}) | ' + ' | '.join(cells)
                     + f' | {int(omega.transitions[a])} |')
    return '\n'.join(lines)


@dataclass(frozen=True)
class PhysicsCheck:
    """One reading of Omega the paper makes, with the probabilities behind it."""

    claim: str
    p_expected: float
    p_opposite: float

    @property
    def holds(self) -> bool:
        """Whether the expected change is more likely than the opposite one."""
        return self.p_expected > self.p_opposite


def physics_checks(omega: Omega) -> tuple[PhysicsCheck, ...]:
    """Return the paper's three readings of Table 2 checked on ``omega``.

    Left engine mostly decreases vx, right engine mostly increases it, main engine mostly
    increases vy.
    """
    labels = list(omega.changes.labels)
    p = omega.probabilities()

    def pair(action: str, attr: str, sign: str) -> tuple[float, float]:
        a = omega.actions.index(action)
        other = '-' if sign == '+' else '+'
        return (float(p[a, labels.index(f'{sign}{attr}')]),
                float(p[a, labels.index(f'{other}{attr}')]))

    return (PhysicsCheck('left engine decreases vx', *pair('left', 'vx', '-')),
            PhysicsCheck('right engine increases vx', *pair('right', 'vx', '+')),
            PhysicsCheck('main engine increases vy', *pair('main', 'vy', '+')))
