"""The visited-state set Psi, bounded, with nearest-state lookup in sub-linear time.

States live in one growable array. A ``scipy.spatial.cKDTree`` (Minkowski p of the metric, on
coordinates scaled by the metric's weights) indexes all but the most recent changes, which are
scanned linearly until they are folded into a rebuilt tree; rebuilds happen when the unindexed
part outgrows a fraction of the indexed part, so insertion stays amortised O(log n) per state and
a lookup never scans more than a small part. ``nearest_linear`` is the paper's linear scan, kept
as the baseline for benchmarks and tests.

Bounding Psi for continuous states (a robot idling for hours must not grow it without end):

* ``deduplicate``: drop a state equal to one already kept (exact; grids);
* ``cell_size``: keep one state per cell ``floor(s / cell_size)`` (continuous states; the first
  state seen in a cell stands for it, so eta is at most one cell diagonal from any visited
  state of that cell);
* ``capacity``: at most this many states, a uniform sample of all distinct states offered
  (reservoir sampling, Algorithm R) drawn with a generator seeded by ``seed``: the same
  stream always gives the same set.

The last two are the pieces in :mod:`selfstab_ros.core.visited_bounds`.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.validation import as_state, as_states
from selfstab_ros.core.visited_bounds import Reservoir, StateKeys

FloatArray = NDArray[np.float64]

_MIN_TAIL = 512
_HARD_TAIL = 50_000


class VisitedStates:
    """A bounded set of visited states with nearest-neighbour queries under a metric.

    Args:
        dim: state dimension.
        metric: distance used for nearest-state queries.
        deduplicate: drop states already present (exact equality). Sensible for grids.
        cell_size: keep one state per cell of this size (one value, or one per attribute);
            None keeps every distinct state.
        capacity: the most states kept (0: no limit); past it a seeded reservoir sample.
        seed: seed of the reservoir's generator.

    """

    def __init__(self, dim: int, metric: Metric, *, deduplicate: bool = False,
                 cell_size: float | Sequence[float] | None = None, capacity: int = 0,
                 seed: int = 0) -> None:
        """Create an empty set."""
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim <= 0:
            raise InvalidInputError(f'state dimension must be a positive integer, got {dim!r}')
        self.dim = int(dim)
        self.metric = metric
        self._keys = StateKeys(self.dim, deduplicate, cell_size)
        self._reservoir = Reservoir(capacity, seed)
        # the bounding parameters, fixed for the set's life
        self.deduplicate = self._keys.deduplicate
        self.cell_size = self._keys.cell_size
        self.capacity = self._reservoir.capacity
        self.seed = self._reservoir.seed
        size = 1024 if self.capacity == 0 else min(1024, self.capacity)
        self._data: FloatArray = np.empty((max(size, 1), self.dim), dtype=np.float64)
        self._n = 0
        self._tree: Any = None
        self._indexed = 0
        self._stale: set[int] = set()  # indexed slots overwritten since the last rebuild
        self._stale_list: list[int] = []
        #: Rebuild the index inside a lookup as soon as :meth:`needs_rebuild` (True), or only
        #: when the owner calls :meth:`rebuild` and past a hard limit (False).
        self.lazy_rebuild = True

    def __len__(self) -> int:
        return self._n

    @property
    def keyed(self) -> bool:
        """Whether states are de-duplicated (exactly or by cell)."""
        return self._keys.keyed

    @property
    def seen(self) -> int:
        """How many distinct states were offered in all (kept or not)."""
        return self._reservoir.seen

    @seen.setter
    def seen(self, value: int) -> None:
        self._reservoir.seen = value

    @property
    def states(self) -> FloatArray:
        """The visited states as an (n, dim) array (a read-only view)."""
        view = self._data[:self._n]
        view.flags.writeable = False
        return view

    def params(self) -> dict[str, Any]:
        """The bounding parameters (JSON-ready; a model file stores them with ``seen``)."""
        return {'deduplicate': self.deduplicate,
                'cell_size': None if self.cell_size is None else list(self.cell_size),
                'capacity': self.capacity, 'seed': self.seed}

    def empty_like(self, metric: Metric | None = None) -> VisitedStates:
        """Return an empty set with the same parameters (and ``metric`` if given)."""
        return VisitedStates(self.dim, metric or self.metric, deduplicate=self.deduplicate,
                             cell_size=self.cell_size, capacity=self.capacity, seed=self.seed)

    def add(self, state: Any) -> bool:
        """Add one state; return whether it was kept (new, and drawn when at capacity)."""
        return self.add_many(as_state(state, self.dim)[None, :]) == 1

    def add_many(self, states: Any) -> int:
        """Add an (n, dim) batch of states in order; return how many were kept."""
        batch = as_states(states, self.dim)
        keys, reservoir = self._keys, self._reservoir
        kept = 0
        if not keys.keyed and reservoir.capacity == 0:
            self._append(batch, [None] * batch.shape[0])
            reservoir.seen += batch.shape[0]
            return batch.shape[0]
        pending: list[int] = []
        pending_keys: list[bytes | None] = []
        pending_set: set[bytes] = set()
        for i, row in enumerate(batch):
            key = keys.key_or_none(row)
            if key is not None:
                if key in keys or key in pending_set:
                    continue
                pending_set.add(key)
            reservoir.seen += 1
            if reservoir.has_room(self._n + len(pending)):
                pending.append(i)
                pending_keys.append(key)
                continue
            # Full: flush what is pending first so slots are real, then draw.
            if pending:
                self._append(batch[pending], pending_keys)
                kept += len(pending)
                pending, pending_keys = [], []
            j = reservoir.draw()
            if j is not None:
                self._replace(j, row, key)
                kept += 1
        if pending:
            self._append(batch[pending], pending_keys)
            kept += len(pending)
        return kept

    def _append(self, batch: FloatArray, keys: list[bytes | None]) -> None:
        n = batch.shape[0]
        if n == 0:
            return
        need = self._n + n
        if need > self._data.shape[0]:
            size = max(need, 2 * self._data.shape[0])
            if self.capacity:
                size = min(size, self.capacity)
            grown = np.empty((size, self.dim), dtype=np.float64)
            grown[:self._n] = self._data[:self._n]
            self._data = grown
        self._data[self._n:need] = batch
        self._keys.append(self._n, keys)
        self._n = need

    def _replace(self, slot: int, row: FloatArray, key: bytes | None) -> None:
        self._data[slot] = row
        self._keys.replace(slot, key)
        if slot < self._indexed and slot not in self._stale:
            self._stale.add(slot)
            self._stale_list.append(slot)

    @classmethod
    def restore(cls, dim: int, metric: Metric, params: dict[str, Any], states: Any,
                seen: int) -> VisitedStates:
        """Rebuild a set from :meth:`params`, its states and ``seen`` (a model file's parts).

        The reservoir's generator continues from a seed derived from ``(seed, seen)``, so
        learning on after a load is deterministic too.

        Raises:
            ConfigError: for parameters or states that do not fit each other.

        """
        if not isinstance(params, dict):
            raise ConfigError(f'visited parameters must be a mapping, got {params!r}')
        out = cls(dim, metric, deduplicate=bool(params.get('deduplicate', False)),
                  cell_size=params.get('cell_size'), capacity=params.get('capacity', 0),
                  seed=params.get('seed', 0))
        batch = as_states(states, dim, what='visited states')
        if out.capacity and batch.shape[0] > out.capacity:
            raise ConfigError(f'{batch.shape[0]} visited states exceed capacity {out.capacity}')
        out.add_many(batch)
        out._reservoir.continue_from(seen)
        return out

    def merge(self, other: VisitedStates) -> int:
        """Fold in ``other``'s states, as if learned after ours; return how many were kept.

        While no capacity is reached the result is exactly what learning both streams one
        after the other keeps (``other``'s states offered in their order). Past the capacity
        the kept states are a weighted sample of the union (seeded), each state standing for
        ``seen / len`` offered ones of its set, so partial sets merge into a sample of all.
        """
        if other.dim != self.dim:
            raise ConfigError(f'cannot merge visited states of dimension {other.dim} into '
                              f'{self.dim}')
        theirs = other.states
        if self.keyed:
            theirs = theirs[self._keys.new_rows(theirs)]
        # Distinct states of other's stream new to ours: exact when other kept all it saw,
        # else estimated from the share of its kept states that are new to us.
        offered = len(theirs)
        if len(other) and other.seen > len(other):
            offered = max(offered, round(other.seen * len(theirs) / len(other)))
        total = self.seen + offered
        if not self.capacity or self._n + len(theirs) <= self.capacity:
            kept = self.add_many(theirs)
            self.seen = total
            return kept
        both = np.concatenate([self._data[:self._n], theirs])
        keep = self._reservoir.merged_sample(self._n, len(theirs), offered)
        kept_theirs = int(np.sum(keep >= self._n))
        self._data = np.empty((self.capacity, self.dim), dtype=np.float64)
        self._n = 0
        self._keys.clear()
        self.rebuild()  # empty: drops the index
        rows = both[keep]
        self._append(rows, [self._keys.key_or_none(r) for r in rows])
        self.seen = total
        return kept_theirs

    def rebuild(self) -> None:
        """Index every state now (otherwise done lazily when the unindexed part grows)."""
        self._stale.clear()
        self._stale_list.clear()
        if self._n == 0:
            self._tree, self._indexed = None, 0
            return
        self._tree = cKDTree(self.metric.scale(self._data[:self._n]), balanced_tree=False,
                             compact_nodes=False)
        self._indexed = self._n

    @property
    def unindexed(self) -> int:
        """States a lookup scans linearly: added or overwritten since the last rebuild."""
        return self._n - self._indexed + len(self._stale)

    def needs_rebuild(self) -> bool:
        """Whether the unindexed part outgrew a quarter of the indexed one (and 512 states)."""
        return self.unindexed > max(_MIN_TAIL, self._indexed // 4)

    def _maybe_rebuild(self) -> None:
        # With lazy_rebuild off the owner calls rebuild() when it suits it (between
        # recoveries); a lookup still rebuilds once the scan would pass the indexed size.
        limit = max(_MIN_TAIL, self._indexed // 4) if self.lazy_rebuild else max(
            _HARD_TAIL, self._indexed)
        if self.unindexed > limit:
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
        if self._tree is not None and len(self._stale) < self._indexed:
            best_index, best_dist = self._tree_nearest(self.metric.scale(s), tolerance)
        if self._indexed < self._n:
            tail = self._data[self._indexed:self._n]
            dists = self.metric.distances(tail, s)
            i = int(np.argmin(dists))
            if dists[i] < best_dist:
                best_index, best_dist = self._indexed + i, float(dists[i])
        if self._stale_list:
            slots = np.asarray(self._stale_list)
            dists = self.metric.distances(self._data[slots], s)
            i = int(np.argmin(dists))
            if dists[i] < best_dist:
                best_index, best_dist = int(slots[i]), float(dists[i])
        return self._data[best_index].copy(), best_dist

    def _tree_nearest(self, query: FloatArray, tolerance: float) -> tuple[int, float]:
        """The nearest indexed state whose slot was not overwritten since the rebuild."""
        p = self.metric.p
        if not self._stale:
            dist, index = self._tree.query(query, p=p, eps=tolerance)
            return int(index), float(dist)
        k = 4
        while True:
            k = min(k, self._indexed)
            dists, indexes = self._tree.query(query, k=k, p=p, eps=tolerance)
            for d, i in zip(np.atleast_1d(dists), np.atleast_1d(indexes)):
                if int(i) not in self._stale:
                    return int(i), float(d)
            if k >= self._indexed:
                return -1, np.inf
            k *= 4

    def nearest_linear(self, state: Any) -> tuple[FloatArray, float]:
        """Return the nearest visited state by scanning all of them (the paper's method)."""
        s = as_state(state, self.dim)
        if self._n == 0:
            raise InvalidInputError('the visited-state set is empty: nothing to stabilize to')
        dists = self.metric.distances(self._data[:self._n], s)
        i = int(np.argmin(dists))
        return self._data[i].copy(), float(dists[i])

    def subset(self, mask: NDArray[np.bool_]) -> VisitedStates:
        """Return a new set, with the same parameters, holding the states where ``mask``."""
        out = self.empty_like()
        out.add_many(self._data[:self._n][mask])
        return out

    def with_metric(self, metric: Metric) -> VisitedStates:
        """Return a copy indexed under another metric."""
        out = self.empty_like(metric)
        out.add_many(self._data[:self._n])
        out.seen = max(out.seen, self.seen)
        return out

