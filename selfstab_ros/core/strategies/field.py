"""``field``: a distance-to-safety field by multi-source BFS over learned-open grid moves."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, CellSet
from selfstab_ros.core.strategies.base import Nudge

FloatArray = NDArray[np.float64]


class FieldStrategy:
    """Multi-source BFS distance-to-safety field over learned-open grid moves.

    Args:
        model: a grid model (integer Sigma) whose L is a bounded box or a cell set.
        block_after: consecutive no-change outcomes of the same (cell, move) before it is
            considered blocked (1 for a deterministic world without pushes; the default 2
            tolerates a push that cancels a nudge; more under action slip).

    """

    name = 'field'

    def __init__(self, model: SafetyModel, *, block_after: int = 2) -> None:
        """Lay out the grid of L and compute the initial field."""
        if model.changes.to_dict().get('type') != 'grid':
            raise ConfigError('the field strategy needs a grid state-change set')
        if block_after < 1:
            raise ConfigError(f'block_after must be >= 1, got {block_after}')
        self.model = model
        self.block_after = block_after
        legit = model.legitimate
        if isinstance(legit, Box):
            if not legit.bounded:
                raise ConfigError('the field strategy needs a bounded legitimate box')
            low = np.ceil(np.asarray(legit.low)).astype(np.int64)
            high = np.floor(np.asarray(legit.high)).astype(np.int64)
            self._origin = low
            self._inside = np.ones(tuple(high - low + 1), dtype=np.bool_)
        elif isinstance(legit, CellSet):
            cells = legit.array.astype(np.int64)
            low, high = cells.min(axis=0), cells.max(axis=0)
            self._origin = low
            self._inside = np.zeros(tuple(high - low + 1), dtype=np.bool_)
            self._inside[tuple((cells - low).T)] = True
        else:
            raise ConfigError('the field strategy needs L as a Box or a CellSet')
        vectors = model.changes.vectors.astype(np.int64)
        self._moves = [j for j in range(vectors.shape[0]) if np.any(vectors[j] != 0)]
        self._vectors = vectors
        shape = self._inside.shape
        self._blocked = {j: np.zeros(shape, dtype=np.bool_) for j in self._moves}
        self._no_progress: dict[tuple[tuple[int, ...], int], int] = {}
        self._field: NDArray[np.float64] | None = None
        self._known_moves: tuple[int, ...] = ()

    def block(self, state: FloatArray, sigma: int) -> None:
        """Mark the move ``sigma`` from ``state`` as blocked (e.g. a wall known in advance)."""
        cell = self._cell(np.asarray(state, dtype=np.float64))
        if cell is None or sigma not in self._blocked:
            raise ConfigError(f'cannot block move {sigma} from {state}: not a move inside L')
        if not self._blocked[sigma][cell]:
            self._blocked[sigma][cell] = True
            self._field = None

    def value(self, state: FloatArray) -> float:
        """Return the field at a state: steps to a visited safe cell (inf: none known)."""
        cell = self._cell(np.asarray(state, dtype=np.float64))
        return np.inf if cell is None else float(self.field()[cell])

    @property
    def origin(self) -> NDArray[np.int64]:
        """The state of field index (0, ..., 0)."""
        return self._origin.copy()

    @property
    def inside(self) -> NDArray[np.bool_]:
        """Mask of the field cells that belong to L."""
        return self._inside.copy()

    @property
    def blocked_edges(self) -> int:
        """Number of (cell, move) edges learned to be blocked."""
        return int(sum(int(b.sum()) for b in self._blocked.values()))

    def _cell(self, state: FloatArray) -> tuple[int, ...] | None:
        idx = np.round(state).astype(np.int64) - self._origin
        if np.any(idx < 0) or np.any(idx >= np.asarray(self._inside.shape)):
            return None
        cell = tuple(int(v) for v in idx)
        return cell if self._inside[cell] else None

    def _compute_field(self) -> NDArray[np.float64]:
        """Breadth-first layers from the safe visited cells, vectorised over the grid."""
        shape = self._inside.shape
        field = np.full(shape, np.inf)
        sources = self.model.safe_visited().states
        frontier = np.zeros(shape, dtype=np.bool_)
        if len(sources):
            idx = np.round(sources).astype(np.int64) - self._origin
            ok = np.all((idx >= 0) & (idx < np.asarray(shape)), axis=1)
            idx = idx[ok]
            frontier[tuple(idx.T)] = True
            frontier &= self._inside
        achievable = self.model.omega.achievable()
        moves = [j for j in self._moves if achievable[j]]
        self._known_moves = tuple(moves)
        level = 0
        while np.any(frontier):
            field[frontier] = level
            new = np.zeros(shape, dtype=np.bool_)
            for j in moves:
                # x reaches the frontier with move j when x + v_j is on it.
                pred = _shift(frontier, -self._vectors[j])
                new |= pred & ~self._blocked[j]
            new &= self._inside & ~np.isfinite(field)
            frontier = new
            level += 1
        return field

    def field(self) -> NDArray[np.float64]:
        """Return the current field: steps to the nearest visited safe cell (inf: unknown)."""
        if self._field is None or tuple(
                j for j in self._moves if self.model.omega.achievable()[j]) != self._known_moves:
            self._field = self._compute_field()
        return self._field

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Make sure the field reflects everything learned so far."""
        self.field()

    def refresh(self) -> None:
        """Recompute the field at the next use (Psi may hold new safe states)."""
        self._field = None

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Descend the field; ties go to the move nearer eta, then the lower class index.

        Moves that would leave L are never chosen. Where the field knows no path (inf), the
        move nearest to eta among the unblocked ones is tried, which explores and learns.
        """
        field = self.field()
        cell = self._cell(state)
        if cell is None:
            return None
        base = np.asarray(cell, dtype=np.int64)
        best: tuple[float, float, int] | None = None
        for j in self._known_moves:
            if self._blocked[j][cell]:
                continue
            nxt = base + self._vectors[j]
            if np.any(nxt < 0) or np.any(nxt >= np.asarray(field.shape)):
                continue  # never leave L on purpose
            if not self._inside[tuple(nxt)]:
                continue
            value = float(field[tuple(nxt)])
            dist = self.model.metric.distance(state + self._vectors[j], target)
            key = (value, dist, j)
            if best is None or key < best:
                best = key
        if best is None:
            return None
        choice = self.model.omega.find_action(best[2])
        if choice is None:
            return None
        return Nudge(choice.action, best[2], choice.probability, choice.confidence)

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """A nudge that changed nothing counts against its edge; enough of them block it.

        A move seen to succeed opens its edge again, so a wall faked by a push heals.
        """
        cell = self._cell(state)
        if cell is None or nudge.sigma not in self._blocked:
            return
        delta = np.round(next_state) - np.round(state)
        for j in self._moves:
            if np.array_equal(delta, self._vectors[j]) and self._blocked[j][cell]:
                self._blocked[j][cell] = False
                self._field = None
        key = (cell, nudge.sigma)
        if not np.any(delta):
            count = self._no_progress.get(key, 0) + 1
            self._no_progress[key] = count
            if count >= self.block_after and not self._blocked[nudge.sigma][cell]:
                self._blocked[nudge.sigma][cell] = True
                self._field = None
        else:
            self._no_progress.pop(key, None)


def _shift(mask: NDArray[np.bool_], offset: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Return ``out[x] = mask[x - offset]`` with False where ``x - offset`` falls outside."""
    out = np.zeros_like(mask)
    src: list[slice] = []
    dst: list[slice] = []
    for k, size in zip(offset.tolist(), mask.shape):
        if abs(k) >= size:
            return out
        if k >= 0:
            src.append(slice(0, size - k))
            dst.append(slice(k, size))
        else:
            src.append(slice(-k, size))
            dst.append(slice(0, size + k))
    out[tuple(dst)] = mask[tuple(src)]
    return out

