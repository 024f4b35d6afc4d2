"""Distance metrics between states: Manhattan, Euclidean, Chebyshev, with per-dimension weights.

A weighted metric is ``d(a, b) = || w * (a - b) ||_p``; scaling coordinates by ``w`` turns it into
a plain p-norm, which is how the visited-state index supports weights.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError

FloatArray = NDArray[np.float64]

_NAMES = {'manhattan': 1.0, 'euclidean': 2.0, 'chebyshev': math.inf}


@dataclass(frozen=True)
class Metric:
    """A weighted p-norm distance; ``p`` is 1 (Manhattan), 2 (Euclidean) or inf (Chebyshev)."""

    p: float = 1.0
    weights: tuple[float, ...] | None = None
    _w: FloatArray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.p not in (1.0, 2.0, math.inf):
            raise ConfigError(f'metric p must be 1, 2 or inf, got {self.p!r}')
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=np.float64)
            if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ConfigError(f'metric weights must be finite and >= 0, got {self.weights!r}')
            object.__setattr__(self, '_w', w)

    @classmethod
    def named(cls, name: str, weights: Any = None) -> Metric:
        """Build a metric from its name: ``manhattan``, ``euclidean`` or ``chebyshev``."""
        try:
            p = _NAMES[name.lower()]
        except (KeyError, AttributeError):
            raise ConfigError(
                f'unknown metric {name!r}; choose one of {sorted(_NAMES)}') from None
        return cls(p=p, weights=None if weights is None else tuple(float(x) for x in weights))

    @property
    def name(self) -> str:
        """The metric's name, as accepted by :meth:`named`."""
        return {1.0: 'manhattan', 2.0: 'euclidean', math.inf: 'chebyshev'}[self.p]

    def scale(self, points: FloatArray) -> FloatArray:
        """Return points with coordinates multiplied by the weights (unchanged when unweighted)."""
        if self._w is None:
            return points
        if points.shape[-1] != self._w.shape[0]:
            raise ConfigError(
                f'metric has {self._w.shape[0]} weights but states have {points.shape[-1]} values')
        return points * self._w

    def norm(self, vectors: FloatArray) -> FloatArray:
        """Return the weighted norm of each vector along the last axis."""
        scaled = self.scale(np.asarray(vectors, dtype=np.float64))
        if self.p == 1.0:
            return np.abs(scaled).sum(axis=-1)
        if self.p == 2.0:
            return np.sqrt((scaled * scaled).sum(axis=-1))
        return np.abs(scaled).max(axis=-1)

    def distance(self, a: FloatArray, b: FloatArray) -> float:
        """Return the distance between two states."""
        return float(self.norm(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)))

    def distances(self, points: FloatArray, b: FloatArray) -> FloatArray:
        """Return the distance of each row of ``points`` to ``b``."""
        return self.norm(np.asarray(points, dtype=np.float64) - np.asarray(b, dtype=np.float64))

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready description (inverse of :meth:`from_dict`)."""
        return {'name': self.name, 'weights': None if self.weights is None else list(self.weights)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Metric:
        """Build a metric from :meth:`to_dict` output."""
        if not isinstance(data, dict) or 'name' not in data:
            raise ConfigError(f'metric description must be a mapping with a name, got {data!r}')
        return cls.named(str(data['name']), data.get('weights'))


MANHATTAN = Metric(1.0)
EUCLIDEAN = Metric(2.0)
