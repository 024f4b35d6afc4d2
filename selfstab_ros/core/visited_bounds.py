"""The two ways Psi is bounded, as pieces of :class:`~selfstab_ros.core.visited.VisitedStates`.

* :class:`StateKeys`: de-duplication, exact (grids) or one state per cell
  ``floor(s / cell_size)``, with the map from a kept state's key to its slot;
* :class:`Reservoir`: at most ``capacity`` states, a uniform sample of all distinct states
  offered (Algorithm R), drawn with a generator seeded by ``seed``.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError

FloatArray = NDArray[np.float64]


class StateKeys:
    """De-duplication of visited states: which key a state has and which slot holds a key.

    Args:
        dim: state dimension.
        deduplicate: drop states already present (exact equality).
        cell_size: keep one state per cell of this size (one value, or one per attribute).

    """

    __slots__ = ('deduplicate', 'cell_size', 'keyed', '_cells', '_slot_of', '_keys')

    def __init__(self, dim: int, deduplicate: bool,
                 cell_size: float | Sequence[float] | None) -> None:
        """Check the cell size; start with no key."""
        self.deduplicate = bool(deduplicate)
        self.cell_size: tuple[float, ...] | None = _cell_size(cell_size, dim)
        #: whether states are de-duplicated (exactly or by cell)
        self.keyed = self.deduplicate or self.cell_size is not None
        self._cells = None if self.cell_size is None else np.asarray(self.cell_size)
        self._slot_of: dict[bytes, int] = {}  # key -> slot
        self._keys: list[bytes | None] = []  # slot -> key

    def key(self, row: FloatArray) -> bytes:
        """Return a state's key: its cell's index, or its exact bytes."""
        if self._cells is not None:
            return np.floor(row / self._cells).astype(np.int64).tobytes()
        return row.tobytes()

    def key_or_none(self, row: FloatArray) -> bytes | None:
        """Return :meth:`key`, or None when states are not de-duplicated."""
        return self.key(row) if self.keyed else None

    def new_rows(self, states: FloatArray) -> list[int]:
        """Return the indexes of the rows whose key is new (to us and to earlier rows)."""
        fresh, keys = [], set()
        for i, row in enumerate(states):
            key = self.key(row)
            if key not in self._slot_of and key not in keys:
                keys.add(key)
                fresh.append(i)
        return fresh

    def __contains__(self, key: object) -> bool:
        """Whether a kept state has this key."""
        return key in self._slot_of

    def append(self, first_slot: int, keys: Iterable[bytes | None]) -> None:
        """Record the keys of states appended at slots ``first_slot``, ``first_slot + 1``..."""
        for slot, key in enumerate(keys, start=first_slot):
            self._keys.append(key)
            if key is not None:
                self._slot_of[key] = slot

    def replace(self, slot: int, key: bytes | None) -> None:
        """The state at ``slot`` was replaced by one with ``key``."""
        old = self._keys[slot]
        if old is not None:
            self._slot_of.pop(old, None)
        self._keys[slot] = key
        if key is not None:
            self._slot_of[key] = slot

    def clear(self) -> None:
        """Forget every key."""
        self._slot_of.clear()
        self._keys.clear()


class Reservoir:
    """Algorithm R over the distinct states offered: which slot a state takes once full.

    Args:
        capacity: the most states kept (0: no limit).
        seed: seed of the generator.

    Attributes:
        seen: how many distinct states were offered in all (kept or not).

    """

    __slots__ = ('capacity', 'seed', 'seen', 'rng')

    def __init__(self, capacity: int, seed: int) -> None:
        """Check the parameters; nothing offered yet."""
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) \
                or capacity < 0:
            raise ConfigError(f'visited capacity must be an integer >= 0, got {capacity!r}')
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f'visited seed must be an integer >= 0, got {seed!r}')
        self.capacity = int(capacity)
        self.seed = int(seed)
        self.seen = 0
        self.rng = np.random.default_rng(self.seed)

    def has_room(self, kept: int) -> bool:
        """Whether one more state fits beside ``kept`` ones without a draw."""
        return self.capacity == 0 or kept < self.capacity

    def draw(self) -> int | None:
        """A state was offered to a full reservoir: return the slot it replaces, or None."""
        j = int(self.rng.integers(0, self.seen))
        return j if j < self.capacity else None

    def continue_from(self, seen: int) -> None:
        """Set ``seen`` (a loaded set) and continue from a generator seeded by (seed, seen).

        Raises:
            ConfigError: for a count that is no integer or is below the states offered so far.

        """
        if isinstance(seen, bool) or not isinstance(seen, (int, np.integer)) or seen < self.seen:
            raise ConfigError(f'visited seen count {seen!r} is below the {self.seen} states kept')
        self.seen = int(seen)
        self.rng = np.random.default_rng([self.seed, self.seen])


    def merged_sample(self, mine: int, theirs: int, offered: int) -> NDArray[np.intp]:
        """Return which of ``mine`` + ``theirs`` states a full reservoir keeps, sorted.

        A weighted sample of ``capacity`` of them without replacement: each of ours stands for
        ``seen / mine`` offered states, each of theirs for ``offered / theirs``.
        """
        w_mine = self.seen / mine if mine else 0.0
        weights = np.concatenate([np.full(mine, w_mine), np.full(theirs, offered / theirs)])
        return np.sort(self.rng.choice(mine + theirs, size=self.capacity, replace=False,
                                       p=weights / weights.sum()))


def _cell_size(value: float | Sequence[float] | None, dim: int) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        cells = np.broadcast_to(np.asarray(value, dtype=np.float64), (dim,))
    except (TypeError, ValueError):
        raise ConfigError(
            f'visited cell_size must be one number or {dim} numbers, got {value!r}') from None
    if not np.all(np.isfinite(cells)) or np.any(cells <= 0):
        raise ConfigError(f'visited cell_size must be finite and > 0, got {value!r}')
    return tuple(float(c) for c in cells)
