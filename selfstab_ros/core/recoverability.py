"""The recoverability condition (paper eq. 3) made checkable before deployment: grid models.

Continuous models are checked on samples (:mod:`selfstab_ros.core.recoverability_continuous`).
For a grid model: every legitimate unsafe state must reach a safe visited state through moves
that Omega knows some action induces. The check builds the same distance-to-safety field the
``field`` strategy uses (multi-source BFS from Psi inside L), optionally with walls known in
advance, and lists the legitimate unsafe states from which no path exists.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.strategies import FieldStrategy

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class RecoverabilityReport:
    """What the check found.

    Attributes:
        unsafe_states: number of legitimate states where Z fails.
        recoverable: how many of them reach a safe visited state.
        unrecoverable: those that do not, sorted.
        max_steps: the longest shortest recovery among the recoverable ones.
        mean_steps: the mean shortest recovery.
        moves: per move of Sigma that Omega knows: (label, best action, P(sigma | action)).

    """

    unsafe_states: int
    recoverable: int
    unrecoverable: tuple[tuple[int, ...], ...]
    max_steps: int
    mean_steps: float
    moves: tuple[tuple[str, str, float], ...]

    @property
    def holds(self) -> bool:
        """Whether the recoverability condition holds: every unsafe state recovers."""
        return not self.unrecoverable

    def to_text(self, limit: int = 20) -> str:
        """Return a human-readable summary (at most ``limit`` unrecoverable states listed)."""
        lines = ['moves Omega can induce:']
        lines += [f'  {label}: action {action} with P = {p:.3f}'
                  for label, action, p in self.moves]
        lines.append(f'legitimate unsafe states: {self.unsafe_states}; recoverable: '
                     f'{self.recoverable}; unrecoverable: {len(self.unrecoverable)}')
        if self.recoverable:
            lines.append(f'shortest recovery: mean {self.mean_steps:.2f} steps, '
                         f'max {self.max_steps} steps')
        if self.unrecoverable:
            shown = ', '.join(str(c) for c in self.unrecoverable[:limit])
            more = len(self.unrecoverable) - limit
            lines.append(f'unrecoverable: {shown}' + (f' and {more} more' if more > 0 else ''))
        lines.append('recoverability condition (paper eq. 3): ' +
                     ('HOLDS' if self.holds else 'FAILS'))
        return '\n'.join(lines)


def check_grid(model: SafetyModel,
               blocked: Iterable[tuple[tuple[int, ...], int]] = ()) -> RecoverabilityReport:
    """Check eq. (3) on a grid model; ``blocked`` lists known walls as (cell, sigma) pairs.

    Raises:
        ConfigError: the model is not a grid model with a bounded L.

    """
    strategy = FieldStrategy(model)
    for cell, sigma in blocked:
        strategy.block(np.asarray(cell, dtype=np.float64), sigma)
    field = strategy.field()
    inside = strategy.inside
    origin = strategy.origin
    cells = np.argwhere(inside) + origin
    safe = model.safe.contains_many(cells.astype(np.float64))
    unsafe_cells = cells[~safe]
    values = field[tuple((unsafe_cells - origin).T)] if len(unsafe_cells) else np.zeros(0)
    finite = np.isfinite(values)
    moves = []
    for j, label in enumerate(model.changes.labels):
        if not np.any(model.changes.vectors[j]):
            continue
        choice = model.omega.find_action(j)
        if choice is not None:
            moves.append((label, model.actions[choice.action], choice.probability))
    unrecoverable = tuple(sorted(tuple(int(v) for v in c) for c in unsafe_cells[~finite]))
    return RecoverabilityReport(
        unsafe_states=int(len(unsafe_cells)), recoverable=int(finite.sum()),
        unrecoverable=unrecoverable,
        max_steps=int(values[finite].max()) if finite.any() else 0,
        mean_steps=float(values[finite].mean()) if finite.any() else 0.0, moves=tuple(moves))


def action_to_sigma(model: SafetyModel) -> dict[int, int]:
    """Map each action to the state change it most often produces (its move), from Omega."""
    out: dict[int, int] = {}
    probs = model.omega.probabilities()
    for a in range(len(model.actions)):
        if model.omega.transitions[a] == 0:
            continue
        out[a] = int(np.argmax(probs[a]))
    if not out:
        raise ConfigError('Omega is empty: the model has learned no action yet')
    return out


class GridPredictor:
    """A grid model's one-step model for the simulated check: Omega's move of each action.

    An action moves the cell by the state change it most often produced (:func:`action_to_sigma`)
    unless a wall known in advance blocks it there (``blocked``: (cell, action) pairs); an
    action Omega never saw is unknown. Index ``n_actions`` (a passed nominal) is unknown.
    """

    name = 'omega moves'

    def __init__(self, model: SafetyModel,
                 blocked: Iterable[tuple[tuple[int, ...], int]] = ()) -> None:
        """Read each action's move from Omega; ``blocked`` lists walls as (cell, action)."""
        moves = np.zeros((len(model.actions) + 1, model.dim))
        known = np.zeros(len(model.actions) + 1, dtype=np.bool_)
        for action, sigma in action_to_sigma(model).items():
            moves[action] = model.changes.vectors[sigma]
            known[action] = True
        self._moves, self._known = moves, known
        self._blocked = {(tuple(int(v) for v in cell), int(a)) for cell, a in blocked}

    def query(self, states: FloatArray, actions: NDArray[np.int64]
              ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """The next cells (a blocked move stays) and whether each action is known."""
        s = np.asarray(states, dtype=np.float64)
        out = s + self._moves[actions]
        for i, (cell, a) in enumerate(zip(s, actions)):
            if (tuple(int(round(v)) for v in cell), int(a)) in self._blocked:
                out[i] = cell
        known: NDArray[np.bool_] = self._known[actions]
        return out, known

    def describe(self, state: FloatArray, action: int) -> tuple[str, str]:
        """Only an action Omega never saw is unknown."""
        return 'action never recorded', 'the action was never recorded'


def legitimate_unsafe_cells(model: SafetyModel) -> FloatArray:
    """Every legitimate cell outside Z of a grid model with a bounded L.

    Raises:
        ConfigError: the model is no grid model with a bounded L.

    """
    strategy = FieldStrategy(model)
    cells = (np.argwhere(strategy.inside) + strategy.origin).astype(np.float64)
    out: FloatArray = cells[~model.safe.contains_many(cells)]
    return out
