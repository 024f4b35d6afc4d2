"""The action-state change table Omega: how often each action produced each state change.

``counts[a, j]`` is the number of transitions under action a that showed change class j, and
``transitions[a]`` the number of transitions under a. P(sigma | a) (paper eq. 6) is
``counts[a, sigma] / transitions[a]``: for single-label Sigma (the maze) that is exactly the
paper's ``Omega[a][sigma] / sum_l Omega[a][l]``; for multi-label Sigma (the lander) it is the
probability that a transition under a shows the change sigma.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.state_changes import StateChanges
from selfstab_ros.core.validation import action_index, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: z-score of the two-sided 95% interval used for the confidence figure.
CONFIDENCE_Z = 1.96


@dataclass(frozen=True)
class ActionChoice:
    """The action most likely to induce a state change, with the evidence for it.

    Attributes:
        action: index of the chosen action.
        probability: P(sigma | action) estimated from Omega.
        confidence: lower bound of the 95% Wilson interval of that probability; it is low when
            the estimate rests on few transitions.
        evidence: number of transitions under the chosen action.

    """

    action: int
    probability: float
    confidence: float
    evidence: int


def wilson_lower_bound(successes: int, trials: int, z: float = CONFIDENCE_Z) -> float:
    """Return the lower bound of the Wilson score interval of a binomial proportion."""
    if trials <= 0:
        return 0.0
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = p + z * z / (2 * trials)
    margin = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    return max(0.0, (centre - margin) / denom)


class Omega:
    """The action-state change table (an n_A x n_Sigma count matrix), with per-action means."""

    def __init__(self, actions: Sequence[str], changes: StateChanges) -> None:
        """Create an empty table for the named actions and the state-change set Sigma."""
        names = tuple(str(a) for a in actions)
        if len(names) == 0 or len(set(names)) != len(names):
            raise ConfigError(f'actions must be distinct names, got {list(actions)!r}')
        self.actions = names
        self.changes = changes
        n_a, n_s = len(names), len(changes.labels)
        self.counts: IntArray = np.zeros((n_a, n_s), dtype=np.int64)
        self.transitions: IntArray = np.zeros(n_a, dtype=np.int64)
        self.delta_sum: FloatArray = np.zeros((n_a, changes.dim), dtype=np.float64)
        self.unclassified = 0
        self._cache: dict[Any, Any] = {}
        self._cache_key: tuple[int, int] = (0, 0)

    def invalidate(self) -> None:
        """Drop cached lookups; call after editing the count or sum arrays in place."""
        self._cache.clear()

    def _cached(self) -> dict[Any, Any]:
        key = (id(self.counts), id(self.transitions))
        if key != self._cache_key:  # arrays were replaced (e.g. by a loader)
            self._cache.clear()
            self._cache_key = key
        return self._cache

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return len(self.actions)

    def record(self, action: int | str, delta: FloatArray) -> tuple[int, ...]:
        """Count one transition under ``action`` that changed the state by ``delta``.

        Returns the class indices it was counted under (empty when unclassified).
        """
        return self.record_many(np.asarray([action_index(action, self.actions)]),
                                np.asarray(delta, dtype=np.float64).reshape(1, -1))[0]

    def record_many(self, actions: Any, deltas: Any) -> list[tuple[int, ...]]:
        """Count a batch of transitions: ``actions`` (n,) indices, ``deltas`` (n, dim)."""
        acts = np.asarray(actions)
        if acts.ndim != 1 or not np.issubdtype(acts.dtype, np.integer):
            raise InvalidInputError('actions must be a vector of action indices')
        if acts.size and (acts.min() < 0 or acts.max() >= self.n_actions):
            raise InvalidInputError(
                f'action index out of range 0..{self.n_actions - 1}: {acts.tolist()[:10]}')
        d = as_states(deltas, self.changes.dim, what='state changes')
        if d.shape[0] != acts.shape[0]:
            raise InvalidInputError(f'{acts.shape[0]} actions but {d.shape[0]} state changes')
        labels = self.changes.classify_many(d)
        np.add.at(self.counts, acts, labels.astype(np.int64))
        np.add.at(self.transitions, acts, 1)
        np.add.at(self.delta_sum, acts, d)
        self.unclassified += int(np.sum(~np.any(labels, axis=1)))
        self._cache.clear()
        return [tuple(int(i) for i in np.flatnonzero(row)) for row in labels]

    def probabilities(self) -> FloatArray:
        """Return the (n_A, n_Sigma) matrix of P(sigma | a); rows of unseen actions are 0."""
        with np.errstate(invalid='ignore', divide='ignore'):
            p = self.counts / self.transitions[:, None]
        probs: FloatArray = np.where(self.transitions[:, None] > 0, p, 0.0)
        return probs

    def probability(self, sigma: int, action: int | str) -> float:
        """Return P(sigma | action)."""
        a = action_index(action, self.actions)
        s = self._sigma(sigma)
        n = int(self.transitions[a])
        return 0.0 if n == 0 else float(self.counts[a, s]) / n

    def mean_change(self, action: int | str) -> FloatArray | None:
        """Return the mean raw state change observed under ``action`` (None if never seen)."""
        a = action_index(action, self.actions)
        n = int(self.transitions[a])
        if n == 0:
            return None
        mean: FloatArray = self.delta_sum[a] / n
        return mean

    def achievable(self) -> NDArray[np.bool_]:
        """Return, per class, whether some action has produced it at least once."""
        cache = self._cached()
        achieved = cache.get('achievable')
        if achieved is None:
            achieved = np.any(self.counts > 0, axis=0)
            achieved.flags.writeable = False
            cache['achievable'] = achieved
        return achieved

    def mean_changes(self) -> tuple[IntArray, FloatArray]:
        """Return the actions seen at least once and their mean raw change (cached)."""
        cache = self._cached()
        means = cache.get('means')
        if means is None:
            seen = self.transitions > 0
            means = (np.flatnonzero(seen), self.delta_sum[seen] / self.transitions[seen][:, None])
            for array in means:
                array.flags.writeable = False
            cache['means'] = means
        return means  # type: ignore[no-any-return]

    def find_action(self, sigma: int, exclude: Sequence[int] = ()) -> ActionChoice | None:
        """Return ``argmax_a P(sigma | a)`` (paper eq. 6), or None if no action produced sigma.

        Ties break deterministically: higher probability, then more evidence, then the lower
        action index. Actions in ``exclude`` are not considered.
        """
        s = self._sigma(sigma)
        cache = self._cached()
        key = ('find', s, tuple(exclude))
        if key in cache:
            return cache[key]  # type: ignore[no-any-return]
        choice = self._find_action(s, exclude)
        cache[key] = choice
        return choice

    def _find_action(self, s: int, exclude: Sequence[int]) -> ActionChoice | None:
        best: tuple[float, int, int] | None = None
        for a in range(self.n_actions):
            if a in exclude:
                continue
            n = int(self.transitions[a])
            c = int(self.counts[a, s])
            if n == 0 or c == 0:
                continue
            key = (c / n, n, -a)
            if best is None or key > best:
                best = key
        if best is None:
            return None
        a = -best[2]
        c = int(self.counts[a, s])
        return ActionChoice(a, best[0], wilson_lower_bound(c, best[1]), best[1])

    def merge(self, other: Omega) -> Omega:
        """Return a new table holding the counts of both (tables learned in several runs)."""
        if other.actions != self.actions or other.changes.to_dict() != self.changes.to_dict():
            raise ConfigError('cannot merge tables with different actions or state changes')
        out = Omega(self.actions, self.changes)
        out.counts = self.counts + other.counts
        out.transitions = self.transitions + other.transitions
        out.delta_sum = self.delta_sum + other.delta_sum
        out.unclassified = self.unclassified + other.unclassified
        return out

    def absorb(self, other: Omega) -> None:
        """Add ``other``'s counts to this table in place (partial tables of one robot)."""
        if other.actions != self.actions or other.changes.to_dict() != self.changes.to_dict():
            raise ConfigError('cannot merge tables with different actions or state changes')
        self.counts = self.counts + other.counts
        self.transitions = self.transitions + other.transitions
        self.delta_sum = self.delta_sum + other.delta_sum
        self.unclassified += other.unclassified
        self._cache.clear()

    def copy(self) -> Omega:
        """Return an independent copy."""
        out = Omega(self.actions, self.changes)
        out.counts = self.counts.copy()
        out.transitions = self.transitions.copy()
        out.delta_sum = self.delta_sum.copy()
        out.unclassified = self.unclassified
        return out

    def table(self) -> str:
        """Return the counts as a markdown table in the shape of the paper's Tables 1 and 2."""
        labels = self.changes.labels
        lines = ['| action | ' + ' | '.join(labels) + ' |',
                 '|---|' + '---|' * len(labels)]
        for a, name in enumerate(self.actions):
            lines.append(f'| {name} | ' + ' | '.join(str(int(v)) for v in self.counts[a]) + ' |')
        return '\n'.join(lines)

    def _sigma(self, sigma: int) -> int:
        if isinstance(sigma, bool) or not isinstance(sigma, (int, np.integer)):
            raise InvalidInputError(f'state-change class {sigma!r} is not an index')
        if not 0 <= int(sigma) < self.counts.shape[1]:
            raise InvalidInputError(
                f'unknown state-change class {sigma}; valid 0..{self.counts.shape[1] - 1}')
        return int(sigma)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Omega):
            return NotImplemented
        return (self.actions == other.actions
                and self.changes.to_dict() == other.changes.to_dict()
                and np.array_equal(self.counts, other.counts)
                and np.array_equal(self.transitions, other.transitions)
                and np.array_equal(self.delta_sum, other.delta_sum)
                and self.unclassified == other.unclassified)

    __hash__ = None  # type: ignore[assignment]
