"""Distances to eta after each state change of Sigma: the paper's greedy sigma, fast."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.strategies.base import Nudge

FloatArray = NDArray[np.float64]

#: The largest state dimension the fast paths serve; larger states take the plain numpy path.
#: ``selfstab bench core`` sets it to 0 to time that path (the one the fast paths replaced).
SMALL_DIM = 8
_new_object = object.__new__


def _nudge(action: int, sigma: int, probability: float, confidence: float,
           keeps_nominal: bool = False) -> Nudge:
    """Return ``Nudge(...)`` of these arguments, equal to it field for field.

    Built without the frozen dataclass's per-field ``object.__setattr__``: a recovering step
    makes one per step.
    """
    nudge: Nudge = _new_object(Nudge)
    nudge.__dict__.update(action=action, sigma=sigma, probability=probability,
                          confidence=confidence, keeps_nominal=keeps_nominal)
    return nudge


#: Arrays of at most this many values (vectors x dimension) are computed in plain Python on
#: lists; larger ones (up to SMALL_DIM) with numpy, preallocated and in place. Both do the
#: same operations in the same order as the plain path, so the results are bit-identical.
SCALAR_VALUES = 16

_add_reduce = np.add.reduce
_max_reduce = np.maximum.reduce


def _row_sum(values: list[float]) -> float:
    """Sum as numpy's ``add.reduce`` sums one contiguous row of up to 128 values.

    Below 8 values one running sum; from 8, eight running sums (every eighth value) added
    pairwise, then the rest one by one: numpy's pairwise summation, so the result is the same
    double. ``test_strategies_fast_path`` checks it against numpy.
    """
    n = len(values)
    if n < 8:
        total = 0.0
        for x in values:
            total += x
        return total
    r0, r1, r2, r3, r4, r5, r6, r7 = values[:8]
    m = n - n % 8
    for i in range(8, m, 8):
        r0 += values[i]
        r1 += values[i + 1]
        r2 += values[i + 2]
        r3 += values[i + 3]
        r4 += values[i + 4]
        r5 += values[i + 5]
        r6 += values[i + 6]
        r7 += values[i + 7]
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(m, n):
        total += values[i]
    return total


class _Geometry:
    """The metric and Sigma's vectors of a model, for fast repeated distance computations.

    The same operations in the same order as :class:`Metric` (bit-identical results) without
    its per-call conversions and checks: nudges are chosen on arrays of 2-20 values, where
    numpy's fixed per-call cost dominates. States of at most :data:`SMALL_DIM` values take the
    scalar path (lists, no numpy call per step); the numpy path stays for larger ones.
    """

    def __init__(self, model: SafetyModel) -> None:
        self.p = model.metric.p
        self.w = None if model.metric.weights is None else np.asarray(model.metric.weights,
                                                                      dtype=np.float64)
        self.vectors = model.changes.vectors
        self.small = 1e-6 * self.vectors
        self.fast = model.dim <= SMALL_DIM and len(self.vectors) <= 128
        self.scalar = self.fast and self.vectors.size <= SCALAR_VALUES
        self.dim = model.dim
        self._buffer = np.empty(self.vectors.shape)
        #: (allowed, any allowed, the disallowed indexes: None, one int, or an index array)
        self._disallowed: tuple[Any, bool, int | NDArray[np.intp] | None] = (None, False, None)
        self._w = None if self.w is None else self.w.tolist()
        self._vectors: list[list[float]] = self.vectors.tolist()
        self._small: list[list[float]] = self.small.tolist()
        self._allowed: tuple[Any, list[bool]] = (None, [])
        self._means: tuple[Any, list[list[float]]] = (None, [])

    def allowed_list(self, allowed: NDArray[np.bool_]) -> list[bool]:
        """``allowed`` as a list (cached while Omega returns the same array)."""
        if self._allowed[0] is not allowed:
            self._allowed = (allowed, allowed.tolist())
        return self._allowed[1]

    def means_list(self, means: FloatArray) -> list[list[float]]:
        """Omega's mean changes as lists (cached while Omega returns the same array)."""
        if self._means[0] is not means:
            self._means = (means, means.tolist())
        return self._means[1]

    def norm(self, d: list[float]) -> float:
        """The scalar path of :meth:`norms` for one difference vector."""
        if self._w is not None:
            d = [x * w for x, w in zip(d, self._w)]
        if self.p == 1.0:
            return _row_sum([abs(x) for x in d])
        if self.p == 2.0:
            return math.sqrt(_row_sum([x * x for x in d]))
        return max([abs(x) for x in d])

    def norms(self, diffs: FloatArray) -> FloatArray:
        scaled = diffs if self.w is None else diffs * self.w
        if self.p == 1.0:
            return np.abs(scaled).sum(axis=-1)
        if self.p == 2.0:
            return np.sqrt((scaled * scaled).sum(axis=-1))
        return np.abs(scaled).max(axis=-1)

    def greedy_sigma(self, state: FloatArray, target: FloatArray,
                     allowed: NDArray[np.bool_]) -> int | None:
        if self.scalar:
            return self.greedy_sigma_lists(state.tolist(), target.tolist(), allowed)
        if self.fast:
            return self._greedy_sigma_in_place(state, target, allowed)
        return self._greedy_sigma_numpy(state, target, allowed)

    def _greedy_sigma_in_place(self, state: FloatArray, target: FloatArray,
                               allowed: NDArray[np.bool_]) -> int | None:
        """:meth:`_greedy_sigma_numpy` with a preallocated buffer and cached masks."""
        if self._disallowed[0] is not allowed:
            off = np.flatnonzero(~allowed)
            index = None if not len(off) else int(off[0]) if len(off) == 1 else off
            self._disallowed = (allowed, bool(allowed.any()), index)
        _, any_allowed, disallowed = self._disallowed
        if not any_allowed:
            return None
        here = self.norm([x - y for x, y in zip(state.tolist(), target.tolist())])
        threshold = 1e-12 * max(1.0, here)
        buffer = self._buffer
        for scale, vectors in ((1.0, self.vectors), (1e-6, self.small)):
            np.add(state, vectors, out=buffer)
            np.subtract(buffer, target, out=buffer)
            # here - norms, written over the norms (a new array of the reduction, not buffer)
            gain = self.norms_in_place(buffer)
            np.subtract(here, gain, out=gain)
            if disallowed is not None:
                gain[disallowed] = -np.inf
            best = int(gain.argmax())
            if gain[best] > threshold * scale:
                return best
        return None

    def norms_in_place(self, diffs: FloatArray) -> FloatArray:
        """:meth:`norms`, overwriting ``diffs``."""
        # ndarray.sum and .max are these reductions behind a Python wrapper (same results).
        if self.w is not None:
            np.multiply(diffs, self.w, out=diffs)
        if self.p == 1.0:
            return _add_reduce(np.abs(diffs, out=diffs), -1)
        if self.p == 2.0:
            return np.sqrt(_add_reduce(np.multiply(diffs, diffs, out=diffs), -1))
        return _max_reduce(np.abs(diffs, out=diffs), -1)

    def greedy_sigma_lists(self, s: list[float], t: list[float],
                           allowed: NDArray[np.bool_]) -> int | None:
        """The scalar path of :meth:`greedy_sigma`, on the state and target as lists."""
        ok = self.allowed_list(allowed)
        if not any(ok):
            return None
        norm = self.norm
        here = norm([x - y for x, y in zip(s, t)])
        threshold = 1e-12 * max(1.0, here)
        for scale, vectors in ((1.0, self._vectors), (1e-6, self._small)):
            best, best_gain = -1, -math.inf
            for j, vector in enumerate(vectors):
                if ok[j]:
                    gain = here - norm([(x + v) - y for x, v, y in zip(s, vector, t)])
                    if gain > best_gain:
                        best, best_gain = j, gain
                    elif gain != gain:  # NaN (an overflow): numpy's argmax rules, not ours
                        return self._greedy_sigma_numpy(np.asarray(s), np.asarray(t), allowed)
            if best >= 0 and best_gain > threshold * scale:
                return best
        return None

    def _greedy_sigma_numpy(self, state: FloatArray, target: FloatArray,
                            allowed: NDArray[np.bool_]) -> int | None:
        if not allowed.any():
            return None
        here = float(self.norms(state - target))
        for scale, vectors in ((1.0, self.vectors), (1e-6, self.small)):
            gain = here - self.norms(state + vectors - target)
            gain[~allowed] = -np.inf
            best = int(gain.argmax())
            if gain[best] > 1e-12 * max(1.0, here) * scale:
                return best
        return None


def _greedy_sigma(model: SafetyModel, state: FloatArray, target: FloatArray,
                  allowed: NDArray[np.bool_]) -> int | None:
    """Return argmin_{j in Sigma, allowed} d(state + j, target) among the changes that help.

    A change helps when it brings the state strictly closer to eta. When every full step
    overshoots (continuous states, representative steps larger than what is left), the
    direction decides: the change whose infinitesimal step reduces the distance most. When
    nothing helps, None: a change that keeps the distance (e.g. of an attribute the metric does
    not weigh) is not a nudge. Ties go to the lower index.
    """
    return _Geometry(model).greedy_sigma(state, target, allowed)

