"""A bounded store of recorded transitions (s, a, s'), for state-conditioned recovery planning.

Omega keeps only how often each action produced each state-change class, the same everywhere in
the state space. A continuous robot's action effect depends on where it is (a lander's side
engine pushes sideways only when it is upright), so a planner needs the transitions themselves
near the current state. This store keeps at most ``capacity`` of them, chosen uniformly from all
offered (reservoir sampling, Algorithm R) with its own seeded generator, so the same stream
always gives the same store.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_CAPACITY = 100_000


class TransitionStore:
    """At most ``capacity`` transitions (s, a, s'), a uniform sample of all offered.

    Args:
        dim: state dimension.
        n_actions: number of actions; an action is an index in ``range(n_actions)``.
        capacity: the most transitions kept (0 keeps none).
        seed: seed of the reservoir's generator.

    Attributes:
        seen: how many transitions were offered in all (kept or not).

    """

    def __init__(self, dim: int, n_actions: int, *, capacity: int = DEFAULT_CAPACITY,
                 seed: int = 0) -> None:
        """Create an empty store."""
        if dim <= 0:
            raise InvalidInputError(f'state dimension must be positive, got {dim}')
        if n_actions <= 0:
            raise InvalidInputError(f'need at least one action, got {n_actions}')
        if capacity < 0:
            raise InvalidInputError(f'capacity must be >= 0, got {capacity}')
        self.dim = dim
        self.n_actions = n_actions
        self.capacity = int(capacity)
        self.seed = int(seed)
        self.seen = 0
        self._rng = np.random.default_rng(self.seed)
        size = min(self.capacity, 1024)
        self._s: FloatArray = np.empty((size, dim), dtype=np.float64)
        self._a: IntArray = np.empty(size, dtype=np.int64)
        self._s2: FloatArray = np.empty((size, dim), dtype=np.float64)
        self._n = 0
        self.version = 0  # bumped on every change, so indexes built on the store know to refresh

    def __len__(self) -> int:
        return self._n

    @property
    def states(self) -> FloatArray:
        """The kept states s, shape (n, dim), read-only."""
        return _readonly(self._s[:self._n])

    @property
    def actions(self) -> IntArray:
        """The kept actions a, shape (n,), read-only."""
        return _readonly(self._a[:self._n])

    @property
    def next_states(self) -> FloatArray:
        """The kept next states s', shape (n, dim), read-only."""
        return _readonly(self._s2[:self._n])

    @property
    def deltas(self) -> FloatArray:
        """The kept state changes s' - s, shape (n, dim)."""
        return self._s2[:self._n] - self._s[:self._n]

    def _grow(self) -> None:
        size = min(self.capacity, max(1024, 2 * len(self._a)))
        for name in ('_s', '_s2'):
            old = getattr(self, name)
            new = np.empty((size, self.dim), dtype=np.float64)
            new[:self._n] = old[:self._n]
            setattr(self, name, new)
        a = np.empty(size, dtype=np.int64)
        a[:self._n] = self._a[:self._n]
        self._a = a

    def _check_action(self, action: int) -> int:
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise InvalidInputError(f'action index {action} outside 0..{self.n_actions - 1}')
        return a

    def add(self, state: Any, action: int, next_state: Any) -> None:
        """Offer one transition; it is kept with probability capacity / seen."""
        s = as_state(state, self.dim)
        s2 = as_state(next_state, self.dim, what='next state')
        a = self._check_action(action)
        self.seen += 1
        if self._n < self.capacity:
            if self._n == len(self._a):
                self._grow()
            i = self._n
            self._n += 1
        else:
            j = int(self._rng.integers(0, self.seen))
            if j >= self.capacity:
                return
            i = j
        self._s[i], self._a[i], self._s2[i] = s, a, s2
        self.version += 1

    def add_many(self, states: Any, actions: Any, next_states: Any) -> None:
        """Offer many transitions, in order (the same result as calling :meth:`add` on each)."""
        s = as_states(states, self.dim)
        s2 = as_states(next_states, self.dim, what='next states')
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        if not len(s) == len(a) == len(s2):
            raise InvalidInputError(
                f'{len(s)} states, {len(a)} actions and {len(s2)} next states differ in number')
        for i in range(len(a)):
            self.add(s[i], int(a[i]), s2[i])

    def merge(self, other: TransitionStore) -> None:
        """Fold ``other`` in: exact concatenation while both fit, else a weighted reservoir.

        While ``len(self) + len(other) <= capacity`` the result is every transition of both,
        self's first. Past that, each kept transition stands for ``seen / len`` offered ones and
        the merged store is a sample of the union with those weights.
        """
        if other.dim != self.dim or other.n_actions != self.n_actions:
            raise InvalidInputError(
                f'cannot merge a store of dimension {other.dim} with {other.n_actions} actions '
                f'into one of dimension {self.dim} with {self.n_actions}')
        total_seen = self.seen + other.seen
        n_all = self._n + other._n
        s = np.concatenate([self._s[:self._n], other._s[:other._n]])
        a = np.concatenate([self._a[:self._n], other._a[:other._n]])
        s2 = np.concatenate([self._s2[:self._n], other._s2[:other._n]])
        if n_all > self.capacity:
            w_self = self.seen / self._n if self._n else 0.0
            w_other = other.seen / other._n if other._n else 0.0
            weights = np.concatenate([np.full(self._n, w_self), np.full(other._n, w_other)])
            keep = self._rng.choice(n_all, size=self.capacity, replace=False,
                                    p=weights / weights.sum())
            keep.sort()
            s, a, s2 = s[keep], a[keep], s2[keep]
        self._s, self._a, self._s2 = s.copy(), a.copy(), s2.copy()
        self._n = len(a)
        self.seen = total_seen
        self.version += 1

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """The arrays a model file stores: ``transition_states``, ``..._actions``, ``..._next``."""
        return {'transition_states': np.ascontiguousarray(self.states),
                'transition_actions': np.ascontiguousarray(self.actions),
                'transition_next': np.ascontiguousarray(self.next_states)}

    def header(self) -> dict[str, int]:
        """The header facts a model file stores beside :meth:`to_arrays`."""
        return {'capacity': self.capacity, 'seen': self.seen, 'seed': self.seed}

    @classmethod
    def from_arrays(cls, dim: int, n_actions: int, header: dict[str, Any],
                    arrays: dict[str, Any]) -> TransitionStore:
        """Rebuild a store from :meth:`header` and :meth:`to_arrays` output; validates all."""
        try:
            capacity = int(header.get('capacity', DEFAULT_CAPACITY))
            seen = int(header.get('seen', 0))
            seed = int(header.get('seed', 0))
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidInputError(f'bad transition store header: {exc}') from None
        store = cls(dim, n_actions, capacity=capacity, seed=seed)
        s = as_states(arrays['transition_states'], dim, what='transition states')
        s2 = as_states(arrays['transition_next'], dim, what='transition next states')
        a = np.asarray(arrays['transition_actions'])
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
            raise InvalidInputError('transition actions must be a vector of integers')
        a = a.astype(np.int64)
        if not len(s) == len(a) == len(s2) or len(a) > capacity:
            raise InvalidInputError(
                f'transition arrays of lengths {len(s)}, {len(a)}, {len(s2)} do not fit '
                f'capacity {capacity}')
        if len(a) and (a.min() < 0 or a.max() >= n_actions):
            raise InvalidInputError(f'transition actions outside 0..{n_actions - 1}')
        if seen < len(a):
            raise InvalidInputError(f'transition store saw {seen} but keeps {len(a)}')
        store._s, store._a, store._s2 = s.copy(), a, s2.copy()
        store._n = len(a)
        store.seen = seen
        return store


def _readonly(view: NDArray[Any]) -> NDArray[Any]:
    view.flags.writeable = False
    return view
