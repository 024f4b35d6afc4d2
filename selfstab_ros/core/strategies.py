"""Recovery strategies: how a stabilizing nudge is chosen while Z fails and L holds.

* ``greedy``: the paper's Algorithm 1 literally. sigma = argmin_{j in Sigma} d(s + j, eta), then
  the action argmax_a P(sigma | a) from Omega. It stalls when a wall blocks the chosen move:
  Omega is per action, so the blocked move (Delta = 0) is chosen again and again.
* ``field``: for grids. A distance-to-safety field by multi-source BFS from the visited safe
  states over the moves Omega knows, inside L; ``block_after`` nudges in a row that changed
  nothing mark that edge blocked, a move seen to succeed opens it again, and the field is
  replanned (D*-Lite in spirit, recomputed since grids are small). In a maze (walls block both
  ways) it recovers wherever a path to a visited safe state exists.
* ``lookahead``: for continuous states. One-step prediction ``s + mean Delta(a)`` from Omega's
  per-action mean change; the action whose prediction is nearest to eta.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import wilson_lower_bound
from selfstab_ros.core.regions import Box, CellSet

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Nudge:
    """A stabilizing nudge: the action to take and why.

    Attributes:
        action: action index.
        sigma: the state-change class it aims for.
        probability: P(sigma | action) from Omega.
        confidence: 95% Wilson lower bound of that probability.
        keeps_nominal: the strategy judged the nominal command (``action``) as good as any
            nudge, so the decision passes the nominal instead of overriding it (minimal
            intervention; only a :class:`NominalAwareStrategy` sets it).

    """

    action: int
    sigma: int
    probability: float
    confidence: float
    keeps_nominal: bool = False


class RecoveryStrategy(Protocol):
    """Chooses nudges during one recovery; may learn from their outcomes."""

    name: str

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Start a recovery from ``state`` towards the target safe state eta."""
        ...

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the next nudge, or None when no known action can make progress."""
        ...

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """Learn from the outcome of a nudge taken at ``state``."""
        ...

    def refresh(self) -> None:
        """Drop what was derived from the model, after Omega or Psi learned more."""
        ...


@runtime_checkable
class NominalAwareStrategy(Protocol):
    """A strategy that can leave a good nominal command in place (minimal intervention).

    The stabilizer calls ``choose_with_nominal`` instead of ``choose`` when it knows the
    nominal's action; a returned nudge with ``keeps_nominal`` set is no override.
    """

    def choose_with_nominal(self, state: FloatArray, target: FloatArray,
                            nominal: int) -> Nudge | None:
        """Return the next nudge, the nominal kept (``keeps_nominal``), or None."""
        ...


@runtime_checkable
class NominalRecorder(Protocol):
    """A strategy that learns the nominal policy from the (state, nominal action) it is shown.

    The stabilizer calls ``record_nominal`` at every step it is given the nominal (inside Z
    too) when ``records_nominal`` is true.
    """

    @property
    def records_nominal(self) -> bool:
        """Whether recording is on (the stabilizer skips the call otherwise)."""
        ...

    def record_nominal(self, state: FloatArray, nominal: int) -> None:
        """Record the nominal's action at ``state``."""
        ...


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


class GreedyStrategy:
    """The paper's Algorithm 1 (lines 5-6), for reproduction."""

    name = 'greedy'

    def __init__(self, model: SafetyModel) -> None:
        """Bind to the model's Omega and Sigma."""
        self.model = model
        self._geometry = _Geometry(model)

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Nothing to prepare: the paper's method keeps no state."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the paper's nudge: best sigma toward eta, then its most likely action."""
        sigma = self._geometry.greedy_sigma(state, target, self.model.omega.achievable())
        if sigma is None:
            return None
        choice = self.model.omega.find_action(sigma)
        if choice is None:
            return None
        return _nudge(choice.action, sigma, choice.probability, choice.confidence)

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """The paper's method does not learn from outcomes."""

    def refresh(self) -> None:
        """Nothing is cached: Omega is read at every choice."""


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


class LookaheadStrategy:
    """One-step look-ahead with Omega's mean change per action (continuous, coupled states)."""

    name = 'lookahead'

    def __init__(self, model: SafetyModel) -> None:
        """Bind to the model's Omega."""
        self.model = model
        self._geometry = _Geometry(model)
        #: Wilson bounds by (count, transitions): the same few pairs recur within a recovery
        self._confidence: dict[tuple[int, int], float] = {}
        self._means_buffer = np.empty((0, model.dim))

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Nothing to prepare."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the action whose expected next state is nearest to eta."""
        omega = self.model.omega
        actions, means = omega.mean_changes()
        if len(actions) == 0:
            return None
        geometry = self._geometry
        if geometry.scalar and means.size <= SCALAR_VALUES:
            s, t = state.tolist(), target.tolist()
            norm = geometry.norm
            dists = [norm([(x + m) - y for x, m, y in zip(s, mean, t)])
                     for mean in geometry.means_list(means)]
            best = min(dists)
            if math.isnan(sum(dists)):  # a NaN (an overflow): numpy's argmin rules
                best_i = int(np.argmin(dists))
            else:
                best_i = dists.index(best)
            action = int(actions[best_i])
            sigma = geometry.greedy_sigma(state, target, omega.achievable())
        else:
            if geometry.fast:  # state + means - target, in place in a buffer of its shape
                buffer = self._means_buffer
                if buffer.shape != means.shape:
                    buffer = self._means_buffer = np.empty(means.shape)
                np.add(state, means, out=buffer)
                np.subtract(buffer, target, out=buffer)
                dists_np = geometry.norms_in_place(buffer)
            else:
                dists_np = geometry.norms(state + means - target)
            action = int(actions[int(dists_np.argmin())])
            sigma = geometry.greedy_sigma(state, target, omega.achievable())
        if sigma is None:
            return _nudge(action, len(self.model.changes.labels) - 1, 0.0, 0.0)
        n = int(omega.transitions[action])
        c = int(omega.counts[action, sigma])
        confidence = self._confidence.get((c, n))
        if confidence is None:
            if len(self._confidence) >= 4096:
                self._confidence.clear()
            confidence = self._confidence[(c, n)] = wilson_lower_bound(c, n)
        return _nudge(action, sigma, c / n, confidence)

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """The look-ahead uses Omega as learned; it does not adapt within a recovery."""

    def refresh(self) -> None:
        """Nothing is cached: Omega is read at every choice."""


STRATEGIES = ('greedy', 'field', 'lookahead', 'plan')


def strategy_problem(name: str, model: SafetyModel) -> str | None:
    """Return why strategy ``name`` cannot serve ``model``, or None when it can.

    An unknown name is a problem too. The check is cheap (no field or index is built).
    """
    if name not in STRATEGIES:
        return f'unknown strategy {name!r}; choose one of {list(STRATEGIES)}'
    if name == 'field':
        if model.changes.to_dict().get('type') != 'grid':
            return 'the field strategy needs a grid state-change set (Sigma of integer moves)'
        legit = model.legitimate
        if isinstance(legit, Box):
            if not legit.bounded:
                return 'the field strategy needs a bounded legitimate box'
        elif not isinstance(legit, CellSet):
            return 'the field strategy needs L as a Box or a CellSet'
    return None


def strategies_for(model: SafetyModel) -> tuple[str, ...]:
    """Return the names in :data:`STRATEGIES` that can serve ``model``, in that order."""
    return tuple(name for name in STRATEGIES if strategy_problem(name, model) is None)


def make_strategy(name: str, model: SafetyModel, **options: Any) -> RecoveryStrategy:
    """Build a strategy by name: ``greedy``, ``field``, ``lookahead`` or ``plan``.

    Raises:
        ConfigError: for an unknown name, a strategy that cannot serve ``model`` (see
            :func:`strategy_problem`) or options the strategy does not take.

    """
    problem = strategy_problem(name, model)
    if problem is not None:
        raise ConfigError(problem)
    try:
        if name == 'greedy':
            return GreedyStrategy(model, **options)
        if name == 'field':
            return FieldStrategy(model, **options)
        if name == 'lookahead':
            return LookaheadStrategy(model, **options)
        if name == 'plan':  # state-conditioned planning on recorded transitions
            from selfstab_ros.core.planner import PlanStrategy
            return PlanStrategy(model, **options)
    except TypeError as exc:
        raise ConfigError(f'bad options for strategy {name!r}: {exc}') from None
    raise ConfigError(f'unknown strategy {name!r}; choose one of {list(STRATEGIES)}')
