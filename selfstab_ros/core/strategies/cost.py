"""What a predicted state costs a planner: d_Z, leaving L, and per-attribute safety terms."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, Region

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class SafetyTerm:
    """An extra cost: ``weight`` times how far an attribute leaves ``[low, high]``, per step.

    For the lander e.g. ``SafetyTerm('angle', -0.3, 0.3, 5.0)`` keeps the planned sequences
    from tilting it over while they push it back into ``|x| <= lambda``.
    """

    attribute: str
    low: float = -math.inf
    high: float = math.inf
    weight: float = 1.0

    def __post_init__(self) -> None:
        if not self.low <= self.high:
            raise ConfigError(f'safety term {self.attribute!r} needs low <= high, '
                              f'got {self.low}, {self.high}')
        if not (self.weight >= 0 and math.isfinite(self.weight)):
            raise ConfigError(f'safety term {self.attribute!r} weight must be finite and >= 0')

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SafetyTerm:
        """Build a term from ``{attribute, low, high, weight}`` (a config file's entry)."""
        try:
            return cls(str(data['attribute']), float(data.get('low', -math.inf)),
                       float(data.get('high', math.inf)), float(data.get('weight', 1.0)))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f'malformed safety term {dict(data)!r}: {exc}') from None




class PlanCost:
    """What a predicted state costs the planner: d_Z, leaving L and the safety terms.

    Regions and terms are kept as (dims, low, high, weights) arrays, the vectorised cost path;
    a Z or L that is no Box is asked row by row.

    Raises:
        ConfigError: a safety term names an attribute the model does not have.

    """

    def __init__(self, model: SafetyModel, safety_terms: Sequence[SafetyTerm] = (),
                 illegitimate_penalty: float = 1000.0) -> None:
        """Check the safety terms against the model's attributes and precompute the columns."""
        names = list(model.state_names)
        for term in safety_terms:
            if term.attribute not in names:
                raise ConfigError(f'safety term attribute {term.attribute!r} is not one of '
                                  f'{names}')
        self.model = model
        self.illegitimate_penalty = illegitimate_penalty
        self._terms = _columns([names.index(t.attribute) for t in safety_terms],
                               [t.low for t in safety_terms],
                               [t.high for t in safety_terms],
                               [t.weight for t in safety_terms])
        self._legit_box = _box_columns(model.legitimate)

    def distance_to_safety(self, states: FloatArray) -> FloatArray:
        """d_Z of each row."""
        return self.model.safe.distances(states, self.model.metric)

    def penalties(self, states: FloatArray) -> FloatArray:
        """Cost of leaving L plus the safety terms, for each row."""
        if self._legit_box is not None:
            dims, low, high, _ = self._legit_box
            v = states[:, dims]
            excess = np.maximum(np.maximum(low - v, v - high), 0.0).sum(axis=1)
        else:
            excess = (~self.model.legitimate.contains_many(states)).astype(np.float64)
        cost: FloatArray = np.where(excess > 0,
                                    self.illegitimate_penalty * (1.0 + excess), 0.0)
        if self._terms is not None:
            dims, low, high, weights = self._terms
            v = states[:, dims]
            cost += np.maximum(np.maximum(low - v, v - high), 0.0) @ weights
        return cost


class _Accrued:
    """The running cost of every node of a rollout tree: summed d_Z (path) and penalties."""

    __slots__ = ('_cost', 'path', 'running')

    def __init__(self, cost: PlanCost) -> None:
        self._cost = cost
        self.path: FloatArray = np.zeros(1)
        self.running: FloatArray = np.zeros(1)

    def branch(self, n: int) -> None:
        """Give each node's n children their parent's sums."""
        self.path = np.repeat(self.path, n)
        self.running = np.repeat(self.running, n)

    def add(self, flat: FloatArray) -> None:
        """Add the cost of one predicted state per node."""
        self.path = self.path + self._cost.distance_to_safety(flat)
        self.running = self.running + self._cost.penalties(flat)

    def result(self, states: FloatArray, path_weight: float, steps: int
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return (costs, terminal d_Z, penalties) with the leaves at ``states``."""
        terminal = self._cost.distance_to_safety(states)
        costs: FloatArray = terminal + path_weight * self.path / steps + self.running
        return costs, terminal, self.running





Columns = tuple[IntArray, FloatArray, FloatArray, FloatArray]


def _columns(dims: Sequence[int], low: Sequence[float], high: Sequence[float],
             weights: Sequence[float]) -> Columns | None:
    if not len(dims):
        return None
    return (np.asarray(dims, dtype=np.int64), np.asarray(low, dtype=np.float64),
            np.asarray(high, dtype=np.float64), np.asarray(weights, dtype=np.float64))


def _box_columns(region: Region) -> Columns | None:
    """A Box's bounded dimensions (unit weights), else None (the per-state path)."""
    if not isinstance(region, Box):
        return None
    low, high = np.asarray(region.low), np.asarray(region.high)
    dims = np.flatnonzero(np.isfinite(low) | np.isfinite(high)).astype(np.int64)
    return dims, low[dims], high[dims], np.ones(len(dims))
