"""The set of state changes Sigma, and how a raw change Delta = s' - s is classified into it.

Two kinds, both behind the ``StateChanges`` protocol:

* ``GridStateChanges``: exact integer vectors (the paper's 5 classes for the maze). A change
  matches at most one class; a change that matches none is *unclassified*.
* ``SignStateChanges``: per-attribute sign with a dead band for continuous states (the paper's
  2 x n classes for the lander, plus "no change"). One transition usually changes several
  attributes at once, so it carries several labels: one ``+i``/``-i`` per attribute whose change
  exceeds the dead band, or the single label ``0`` when none does.

Each class has a representative vector, used by strategies that predict ``s + sigma``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@runtime_checkable
class StateChanges(Protocol):
    """A finite set of state-change classes Sigma."""

    @property
    def dim(self) -> int:
        """Dimension of the state vectors."""
        ...

    @property
    def labels(self) -> tuple[str, ...]:
        """A short name for each class, in index order."""
        ...

    @property
    def vectors(self) -> FloatArray:
        """The representative change of each class, shape (n_sigma, dim)."""
        ...

    @property
    def multi_label(self) -> bool:
        """Whether one transition may carry several labels."""
        ...

    def classify(self, delta: FloatArray) -> tuple[int, ...]:
        """Return the class indices of one raw change (empty if unclassified)."""
        ...

    def classify_many(self, deltas: FloatArray) -> NDArray[np.bool_]:
        """Return an (n, n_sigma) label matrix for an (n, dim) array of changes."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description (see :func:`state_changes_from_dict`)."""
        ...


@dataclass(frozen=True)
class GridStateChanges:
    """Exact integer state changes, e.g. ``(1,0), (-1,0), (0,1), (0,-1), (0,0)``."""

    changes: tuple[tuple[int, ...], ...]
    _vectors: FloatArray = field(init=False, repr=False, compare=False)
    _index: dict[tuple[int, ...], int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.changes) == 0:
            raise ConfigError('a grid state-change set needs at least one change')
        arr = np.asarray(self.changes, dtype=np.float64)
        if arr.ndim != 2 or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ConfigError(f'grid state changes must be integer vectors: {self.changes!r}')
        changes = tuple(tuple(int(v) for v in row) for row in arr)
        if len(set(changes)) != len(changes):
            raise ConfigError(f'grid state changes repeat a vector: {changes!r}')
        object.__setattr__(self, 'changes', changes)
        object.__setattr__(self, '_vectors', arr)
        object.__setattr__(self, '_index', {c: i for i, c in enumerate(changes)})

    @classmethod
    def unit_moves(cls, dim: int = 2) -> GridStateChanges:
        """Unit moves along each axis, then no change: the paper's maze Sigma for ``dim=2``."""
        rows: list[tuple[int, ...]] = []
        for axis in range(dim):
            for sign in (1, -1):
                rows.append(tuple(sign if i == axis else 0 for i in range(dim)))
        rows.append(tuple(0 for _ in range(dim)))
        return cls(tuple(rows))

    @property
    def dim(self) -> int:
        """Dimension of the state vectors."""
        return len(self.changes[0])

    @property
    def labels(self) -> tuple[str, ...]:
        """Class names like ``(1,0)``."""
        return tuple('(' + ','.join(str(v) for v in c) + ')' for c in self.changes)

    @property
    def vectors(self) -> FloatArray:
        """The change vectors, shape (n_sigma, dim)."""
        return self._vectors

    @property
    def multi_label(self) -> bool:
        """Grid changes carry exactly one label."""
        return False

    def classify(self, delta: FloatArray) -> tuple[int, ...]:
        """Return ``(index,)`` for an exact match, ``()`` otherwise."""
        d = as_state(delta, self.dim, what='state change')
        rounded = np.round(d)
        if np.any(np.abs(d - rounded) > 1e-9):
            return ()
        index = self._index.get(tuple(int(v) for v in rounded))
        return () if index is None else (index,)

    def classify_many(self, deltas: FloatArray) -> NDArray[np.bool_]:
        """Return the (n, n_sigma) one-hot label matrix (all-False rows are unclassified)."""
        d = as_states(deltas, self.dim, what='state changes')
        return np.all(np.abs(d[:, None, :] - self._vectors[None, :, :]) <= 1e-9, axis=2)

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description."""
        return {'type': 'grid', 'changes': [list(c) for c in self.changes]}


@dataclass(frozen=True)
class SignStateChanges:
    """Per-attribute sign classes ``+name``/``-name`` for each attribute, then ``0``.

    ``dead_band[i]``: a change of attribute i with ``|delta_i| <= dead_band[i]`` counts as no
    change of that attribute. ``step[i]``: the magnitude of the representative vector of the
    classes of attribute i (default 1).
    """

    names: tuple[str, ...]
    dead_band: tuple[float, ...]
    step: tuple[float, ...] | None = None
    _vectors: FloatArray = field(init=False, repr=False, compare=False)
    _band: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.names)
        if n == 0:
            raise ConfigError('a sign state-change set needs at least one attribute')
        band = np.broadcast_to(np.asarray(self.dead_band, dtype=np.float64), (n,)).copy()
        if not np.all(np.isfinite(band)) or np.any(band < 0):
            raise ConfigError(f'dead band must be finite and >= 0: {self.dead_band!r}')
        step = np.ones(n) if self.step is None else np.broadcast_to(
            np.asarray(self.step, dtype=np.float64), (n,)).copy()
        if not np.all(np.isfinite(step)) or np.any(step <= 0):
            raise ConfigError(f'step must be finite and > 0: {self.step!r}')
        vectors = np.zeros((2 * n + 1, n))
        for i in range(n):
            vectors[2 * i, i] = step[i]
            vectors[2 * i + 1, i] = -step[i]
        object.__setattr__(self, 'names', tuple(str(x) for x in self.names))
        object.__setattr__(self, 'dead_band', tuple(float(x) for x in band))
        object.__setattr__(self, 'step', tuple(float(x) for x in step))
        object.__setattr__(self, '_vectors', vectors)
        object.__setattr__(self, '_band', band)

    @classmethod
    def for_attributes(cls, names: Sequence[str], dead_band: float | Sequence[float] = 0.0,
                       step: float | Sequence[float] | None = None) -> SignStateChanges:
        """Build the 2 x n + 1 classes for the named attributes."""
        n = len(names)
        band = tuple(np.broadcast_to(np.asarray(dead_band, dtype=np.float64), (n,)).tolist())
        steps = None if step is None else tuple(
            np.broadcast_to(np.asarray(step, dtype=np.float64), (n,)).tolist())
        return cls(tuple(names), band, steps)

    @property
    def dim(self) -> int:
        """Dimension of the state vectors."""
        return len(self.names)

    @property
    def labels(self) -> tuple[str, ...]:
        """Class names ``+x, -x, +y, -y, ..., 0``."""
        out: list[str] = []
        for name in self.names:
            out.extend((f'+{name}', f'-{name}'))
        out.append('0')
        return tuple(out)

    @property
    def vectors(self) -> FloatArray:
        """Representative changes: ``+-step_i`` along attribute i, then the zero vector."""
        return self._vectors

    @property
    def multi_label(self) -> bool:
        """One transition may change several attributes."""
        return True

    def classify(self, delta: FloatArray) -> tuple[int, ...]:
        """Return one label per attribute that changed beyond the dead band, or ``(0-class,)``."""
        d = as_state(delta, self.dim, what='state change')
        row = self._labels(d[None, :])[0]
        return tuple(int(i) for i in np.flatnonzero(row))

    def _labels(self, d: FloatArray) -> NDArray[np.bool_]:
        n = self.dim
        out = np.zeros((d.shape[0], 2 * n + 1), dtype=np.bool_)
        out[:, 0:2 * n:2] = d > self._band
        out[:, 1:2 * n:2] = d < -self._band
        out[:, 2 * n] = ~np.any(out[:, :2 * n], axis=1)
        return out

    def classify_many(self, deltas: FloatArray) -> NDArray[np.bool_]:
        """Return the (n, 2 * dim + 1) multi-hot label matrix."""
        return self._labels(as_states(deltas, self.dim, what='state changes'))

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description."""
        return {'type': 'sign', 'names': list(self.names), 'dead_band': list(self.dead_band),
                'step': list(self.step) if self.step is not None else None}


def state_changes_from_dict(data: dict[str, Any]) -> StateChanges:
    """Build a state-change set from its ``to_dict`` description.

    Raises:
        ConfigError: for an unknown type or malformed fields.

    """
    if not isinstance(data, dict):
        raise ConfigError(f'state-change description must be a mapping, got {data!r}')
    kind = data.get('type')
    try:
        if kind == 'grid':
            return GridStateChanges(tuple(tuple(int(v) for v in c) for c in data['changes']))
        if kind == 'sign':
            return SignStateChanges.for_attributes(
                [str(n) for n in data['names']], data['dead_band'], data.get('step'))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f'malformed {kind} state changes {data!r}: {exc}') from None
    raise ConfigError(f'unknown state-change type {kind!r}; expected "grid" or "sign"')
