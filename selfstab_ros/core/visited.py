"""The visited-state set Psi, with nearest-state lookup in sub-linear time.

States live in one growable array. A ``scipy.spatial.cKDTree`` (Minkowski p of the metric, on
coordinates scaled by the metric's weights) indexes all but the most recent additions, which are
scanned linearly until they are folded into a rebuilt tree; rebuilds happen when the unindexed
tail outgrows a fraction of the indexed part, so insertion stays amortised O(log n) per state and
a lookup never scans more than a small tail. ``nearest_linear`` is the paper's linear scan, kept
as the baseline for benchmarks and tests.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]

_MIN_TAIL = 512


class VisitedStates:
    """A growing set of visited states with nearest-neighbour queries under a metric.

    Args:
        dim: state dimension.
        metric: distance used for nearest-state queries.
        deduplicate: drop states already present (exact equality). Sensible for grids; for
            continuous states it only costs memory and time, so it defaults to off there.

    """

    def __init__(self, dim: int, metric: Metric, *, deduplicate: bool = False) -> None:
        """Create an empty set."""
        if dim <= 0:
            raise InvalidInputError(f'state dimension must be positive, got {dim}')
        self.dim = dim
        self.metric = metric
        self.deduplicate = deduplicate
        self._data: FloatArray = np.empty((1024, dim), dtype=np.float64)
        self._n = 0
        self._seen: set[bytes] = set()
        self._tree: Any = None
        self._indexed = 0

    def __len__(self) -> int:
        return self._n

    @property
    def states(self) -> FloatArray:
        """The visited states as an (n, dim) array (a read-only view)."""
        view = self._data[:self._n]
        view.flags.writeable = False
        return view

    def add(self, state: Any) -> bool:
        """Add one state; return whether it was new (always True without deduplication)."""
        return self.add_many(as_state(state, self.dim)[None, :]) == 1

    def add_many(self, states: Any) -> int:
        """Add an (n, dim) batch of states; return how many were added."""
        batch = as_states(states, self.dim)
        if self.deduplicate:
            keep = []
            for i, row in enumerate(batch):
                key = row.tobytes()
                if key not in self._seen:
                    self._seen.add(key)
                    keep.append(i)
            batch = batch[keep]
        n = batch.shape[0]
        if n == 0:
            return 0
        need = self._n + n
        if need > self._data.shape[0]:
            grown = np.empty((max(need, 2 * self._data.shape[0]), self.dim), dtype=np.float64)
            grown[:self._n] = self._data[:self._n]
            self._data = grown
        self._data[self._n:need] = batch
        self._n = need
        return n

    def rebuild(self) -> None:
        """Index every state now (otherwise done lazily when the tail grows)."""
        if self._n == 0:
            self._tree, self._indexed = None, 0
            return
        self._tree = cKDTree(self.metric.scale(self._data[:self._n]), balanced_tree=False,
                             compact_nodes=False)
        self._indexed = self._n

    def _maybe_rebuild(self) -> None:
        tail = self._n - self._indexed
        if tail > max(_MIN_TAIL, self._indexed // 4):
            self.rebuild()

    def nearest(self, state: Any, tolerance: float = 0.0) -> tuple[FloatArray, float]:
        """Return the visited state nearest to ``state`` and its distance.

        ``tolerance`` eps > 0 allows an approximate answer, at most (1 + eps) times the true
        nearest distance (scipy's ``eps``): in many dimensions it makes a lookup several times
        faster. Ties go to the earliest added state among equals in the tail scan; within the
        tree the choice among exact ties is the tree's.

        Raises:
            InvalidInputError: for a malformed state or when the set is empty.

        """
        s = as_state(state, self.dim)
        if self._n == 0:
            raise InvalidInputError('the visited-state set is empty: nothing to stabilize to')
        self._maybe_rebuild()
        best_index, best_dist = -1, np.inf
        if self._tree is not None:
            dist, index = self._tree.query(self.metric.scale(s), p=self.metric.p, eps=tolerance)
            best_index, best_dist = int(index), float(dist)
        if self._indexed < self._n:
            tail = self._data[self._indexed:self._n]
            dists = self.metric.distances(tail, s)
            i = int(np.argmin(dists))
            if dists[i] < best_dist:
                best_index, best_dist = self._indexed + i, float(dists[i])
        return self._data[best_index].copy(), best_dist

    def nearest_linear(self, state: Any) -> tuple[FloatArray, float]:
        """Return the nearest visited state by scanning all of them (the paper's method)."""
        s = as_state(state, self.dim)
        if self._n == 0:
            raise InvalidInputError('the visited-state set is empty: nothing to stabilize to')
        dists = self.metric.distances(self._data[:self._n], s)
        i = int(np.argmin(dists))
        return self._data[i].copy(), float(dists[i])

    def subset(self, mask: NDArray[np.bool_]) -> VisitedStates:
        """Return a new set holding the states where ``mask`` is True."""
        out = VisitedStates(self.dim, self.metric, deduplicate=self.deduplicate)
        out.add_many(self._data[:self._n][mask])
        return out

    def with_metric(self, metric: Metric) -> VisitedStates:
        """Return a copy indexed under another metric."""
        out = VisitedStates(self.dim, metric, deduplicate=self.deduplicate)
        out.add_many(self._data[:self._n])
        return out
