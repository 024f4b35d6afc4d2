"""Regions of the state space behind the legitimacy predicate L and the safety predicate Z.

A region answers membership and distance; ``Box`` (axis-aligned, any dimension, bounds may be
infinite) and ``CellSet`` (a finite set of grid cells) implement the ``Region`` protocol.
The distance to safety d_Z of paper eq. (1) is ``safe_region.distance(state, metric)``.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@runtime_checkable
class Region(Protocol):
    """A subset of the state space."""

    @property
    def dim(self) -> int:
        """Dimension of the states this region holds."""
        ...

    def contains(self, state: FloatArray) -> bool:
        """Return whether the state lies in the region."""
        ...

    def contains_many(self, states: FloatArray) -> BoolArray:
        """Return membership for each row of an (n, dim) array."""
        ...

    def distance(self, state: FloatArray, metric: Metric) -> float:
        """Return the distance from the state to the nearest point of the region (0 inside)."""
        ...

    def distances(self, states: FloatArray, metric: Metric) -> FloatArray:
        """Return :meth:`distance` of each row of an (n, dim) array."""
        ...

    def nearest(self, state: FloatArray, metric: Metric) -> FloatArray:
        """Return a nearest point of the region to the state."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description (see :func:`region_from_dict`)."""
        ...


@dataclass(frozen=True)
class Box:
    """The axis-aligned box ``low <= x <= high`` (inclusive); bounds may be +-inf."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    _low: FloatArray = field(init=False, repr=False, compare=False)
    _high: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        low = np.asarray(self.low, dtype=np.float64)
        high = np.asarray(self.high, dtype=np.float64)
        if low.ndim != 1 or low.shape != high.shape or low.shape[0] == 0:
            raise ConfigError(f'box bounds must be equal-length vectors: {self.low}, {self.high}')
        if np.any(np.isnan(low)) or np.any(np.isnan(high)) or np.any(low > high):
            raise ConfigError(f'box needs low <= high in every dimension: {self.low}, {self.high}')
        object.__setattr__(self, 'low', tuple(float(x) for x in low))
        object.__setattr__(self, 'high', tuple(float(x) for x in high))
        object.__setattr__(self, '_low', low)
        object.__setattr__(self, '_high', high)

    @classmethod
    def from_bounds(cls, low: Iterable[float], high: Iterable[float]) -> Box:
        """Build a box from two iterables of bounds."""
        return cls(tuple(float(x) for x in low), tuple(float(x) for x in high))

    @property
    def dim(self) -> int:
        """Dimension of the box."""
        return len(self.low)

    @property
    def bounded(self) -> bool:
        """Whether every bound is finite."""
        return bool(np.all(np.isfinite(self._low)) and np.all(np.isfinite(self._high)))

    def contains(self, state: FloatArray) -> bool:
        """Return whether ``low <= state <= high`` holds in every dimension."""
        s = as_state(state, self.dim)
        return bool((s >= self._low).all() and (s <= self._high).all())

    def contains_many(self, states: FloatArray) -> BoolArray:
        """Return membership for each row of an (n, dim) array."""
        s = as_states(states, self.dim)
        inside: BoolArray = np.all((s >= self._low) & (s <= self._high), axis=1)
        return inside

    def nearest(self, state: FloatArray, metric: Metric) -> FloatArray:
        """Return the nearest point of the box: the clamp, nearest under any weighted p-norm."""
        clamped: FloatArray = np.clip(as_state(state, self.dim), self._low, self._high)
        return clamped

    def distance(self, state: FloatArray, metric: Metric) -> float:
        """Return d(state, box) under ``metric`` (0 inside)."""
        s = as_state(state, self.dim)
        return float(metric.norm(s - np.clip(s, self._low, self._high)))

    def distances(self, states: FloatArray, metric: Metric) -> FloatArray:
        """Return d(state, box) of each row."""
        s = as_states(states, self.dim)
        return metric.norm(s - np.clip(s, self._low, self._high))

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description; infinite bounds are written as strings."""
        return {'type': 'box', 'low': [_json_float(x) for x in self.low],
                'high': [_json_float(x) for x in self.high]}


@dataclass(frozen=True)
class CellSet:
    """A finite set of grid cells (integer-valued states)."""

    cells: tuple[tuple[int, ...], ...]
    _set: frozenset[tuple[int, ...]] = field(init=False, repr=False, compare=False)
    _array: FloatArray = field(init=False, repr=False, compare=False)
    _trees: dict[Metric, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.cells) == 0:
            raise ConfigError('a cell set needs at least one cell')
        arr = np.asarray(self.cells, dtype=np.float64)
        if arr.ndim != 2 or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ConfigError('cells must be equal-length tuples of integers')
        cells = tuple(sorted({tuple(int(v) for v in row) for row in arr}))
        object.__setattr__(self, 'cells', cells)
        object.__setattr__(self, '_set', frozenset(cells))
        object.__setattr__(self, '_array', np.asarray(cells, dtype=np.float64))
        object.__setattr__(self, '_trees', {})

    @classmethod
    def from_cells(cls, cells: Iterable[Iterable[int]]) -> CellSet:
        """Build a cell set from any iterable of integer tuples."""
        return cls(tuple(tuple(c) for c in cells))

    @property
    def dim(self) -> int:
        """Dimension of the cells."""
        return len(self.cells[0])

    @property
    def array(self) -> FloatArray:
        """The cells as a sorted (n, dim) float array."""
        return self._array

    def contains(self, state: FloatArray) -> bool:
        """Return whether the state is one of the cells."""
        s = as_state(state, self.dim)
        if np.any(s != np.round(s)):
            return False
        return tuple(int(v) for v in s) in self._set

    def contains_many(self, states: FloatArray) -> BoolArray:
        """Return membership for each row of an (n, dim) array."""
        s = as_states(states, self.dim)
        return np.fromiter((self.contains(row) for row in s), dtype=np.bool_, count=s.shape[0])

    def _tree(self, metric: Metric) -> Any:
        tree = self._trees.get(metric)
        if tree is None:
            tree = cKDTree(metric.scale(self._array))
            self._trees[metric] = tree
        return tree

    def nearest(self, state: FloatArray, metric: Metric) -> FloatArray:
        """Return a nearest cell."""
        s = as_state(state, self.dim)
        _, index = self._tree(metric).query(metric.scale(s), p=metric.p)
        nearest_cell: FloatArray = self._array[int(index)].copy()
        return nearest_cell

    def distance(self, state: FloatArray, metric: Metric) -> float:
        """Return the distance to the nearest cell (0 for a member)."""
        s = as_state(state, self.dim)
        dist, _ = self._tree(metric).query(metric.scale(s), p=metric.p)
        return float(dist)

    def distances(self, states: FloatArray, metric: Metric) -> FloatArray:
        """Return the distance of each row to its nearest cell."""
        s = as_states(states, self.dim)
        dist, _ = self._tree(metric).query(metric.scale(s), p=metric.p)
        out: FloatArray = np.asarray(dist, dtype=np.float64).reshape(len(s))
        return out

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description."""
        return {'type': 'cells', 'cells': [list(c) for c in self.cells]}


def _json_float(x: float) -> float | str:
    return x if np.isfinite(x) else ('inf' if x > 0 else '-inf')


def region_from_dict(data: dict[str, Any]) -> Region:
    """Build a region from its ``to_dict`` description.

    Raises:
        ConfigError: for an unknown type or malformed bounds.

    """
    if not isinstance(data, dict):
        raise ConfigError(f'region description must be a mapping, got {data!r}')
    kind = data.get('type')
    try:
        if kind == 'box':
            return Box.from_bounds((float(x) for x in data['low']),
                                   (float(x) for x in data['high']))
        if kind == 'cells':
            return CellSet.from_cells(data['cells'])
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f'malformed {kind} region {data!r}: {exc}') from None
    raise ConfigError(f'unknown region type {kind!r}; expected "box" or "cells"')
