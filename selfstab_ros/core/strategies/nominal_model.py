"""A model of the nominal policy: its action at a state, from the pairs the supervisor saw."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.validation import as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class NominalModel:
    """A model of the nominal policy: its action at a state from its recorded (state, action).

    A bounded ring buffer of the most recent ``capacity`` pairs the supervisor saw (every
    control step, inside Z too); the action predicted at a state is the majority of the
    actions of its ``k`` nearest recorded pairs (in the state space normalised by ``scale``;
    ties go to the nearer pairs' action). The KD-tree is rebuilt only when ``rebuild_every``
    pairs were added since the last build (or the scale changed), at the next prediction.

    Args:
        dim: state dimension.
        n_actions: number of actions (a recorded action outside 0..n_actions-1 is ignored).
        capacity: the most pairs kept (the oldest are overwritten).
        k: nearest pairs per prediction.
        rebuild_every: additions between two KD-tree builds.

    """

    def __init__(self, dim: int, n_actions: int, *, capacity: int = 20_000, k: int = 5,
                 rebuild_every: int = 1000) -> None:
        """Allocate the buffer; nothing is recorded yet."""
        if capacity < 1 or k < 1 or rebuild_every < 1:
            raise ConfigError(f'nominal model capacity, k and rebuild_every must be >= 1, '
                              f'got {capacity}, {k}, {rebuild_every}')
        self.dim, self.n_actions = int(dim), int(n_actions)
        self.capacity, self.k, self.rebuild_every = int(capacity), int(k), int(rebuild_every)
        self._states: FloatArray = np.zeros((self.capacity, self.dim))
        self._actions: IntArray = np.zeros(self.capacity, dtype=np.int64)
        self._size = 0
        self._next = 0
        self._added_since_build = 0
        self._tree: Any = None
        self._tree_actions: IntArray = np.zeros(0, dtype=np.int64)
        self._tree_scale: FloatArray | None = None
        self.builds = 0

    def __len__(self) -> int:
        """Return the number of pairs held (at most ``capacity``)."""
        return self._size

    def record(self, state: Any, action: int) -> None:
        """Record that the nominal policy chose ``action`` at ``state`` (O(1), no rebuild)."""
        if not 0 <= action < self.n_actions:
            return
        self._states[self._next] = state
        self._actions[self._next] = action
        self._next = (self._next + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        self._added_since_build += 1

    def ready(self) -> bool:
        """Return whether at least ``k`` pairs are recorded (a prediction needs them)."""
        return self._size >= self.k

    def _build(self, scale: FloatArray) -> None:
        n = self._size
        self._tree = cKDTree(self._states[:n] / scale)
        self._tree_actions = self._actions[:n].copy()
        self._tree_scale = scale.copy()
        self._added_since_build = 0
        self.builds += 1

    def predict(self, states: Any, scale: FloatArray | Sequence[float] | None = None
                ) -> IntArray:
        """Return the predicted nominal action at each state row (majority of the k nearest).

        ``scale``: per-attribute normalisation (default the recorded states' spread).

        Raises:
            InvalidInputError: when fewer than ``k`` pairs are recorded.

        """
        sc = self.index(scale)
        return self._vote(as_states(states, self.dim) / sc)

    def index(self, scale: FloatArray | Sequence[float] | None = None) -> FloatArray:
        """Build the KD-tree when due (or for a new ``scale``); return the scale it uses.

        Raises:
            InvalidInputError: when fewer than ``k`` pairs are recorded.

        """
        if not self.ready():
            raise InvalidInputError(f'nominal model holds {self._size} pairs, needs k={self.k}')
        due = self._tree is None or self._added_since_build >= self.rebuild_every
        if scale is not None:
            sc: FloatArray = np.asarray(scale, dtype=np.float64)
        elif due or self._tree_scale is None:
            spread = self._states[:self._size].std(axis=0)  # fixed until the next build
            sc = np.where(spread > 1e-9, spread, 1.0)
        else:
            sc = self._tree_scale
        if due or self._tree_scale is None or not np.array_equal(sc, self._tree_scale):
            self._build(sc)
        return sc

    def lookup(self, state: FloatArray) -> int:
        """The predicted action at one state row on the index :meth:`index` last built.

        The hot path of a rollout (:meth:`index` first, nothing recorded between): no
        validation, no rebuild, the same vote as :meth:`predict`.
        """
        if self._tree_scale is None:
            raise InvalidInputError('nominal model: lookup before the index is built')
        k = min(self.k, len(self._tree_actions))
        _, idx = self._tree.query(state / self._tree_scale, k=k)
        votes = np.bincount(self._tree_actions[np.atleast_1d(idx)], weights=_weights(k),
                            minlength=self.n_actions)
        return int(np.argmax(votes))

    def _vote(self, pts: FloatArray) -> IntArray:
        """The majority of the k nearest pairs' actions at scaled state rows."""
        k = min(self.k, len(self._tree_actions))
        _, idx = self._tree.query(pts, k=k)
        idx = np.asarray(idx, dtype=np.int64).reshape(len(pts), k)
        votes = np.zeros((len(pts), self.n_actions))
        np.add.at(votes, (np.arange(len(pts))[:, None], self._tree_actions[idx]), _weights(k))
        out: IntArray = np.argmax(votes, axis=1).astype(np.int64)
        return out


def _weights(k: int) -> FloatArray:
    """One vote per neighbour, plus a tie-break below one vote that favours the nearer ones."""
    out: FloatArray = 1.0 + (k - np.arange(k)) / (k * (k + 1.0))
    return out
