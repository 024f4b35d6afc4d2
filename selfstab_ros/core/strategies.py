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


class _Geometry:
    """The metric and Sigma's vectors of a model, for fast repeated distance computations.

    The same operations in the same order as :class:`Metric` (bit-identical results) without
    its per-call conversions and checks: nudges are chosen on arrays of 2-20 values, where
    numpy's fixed per-call cost dominates.
    """

    def __init__(self, model: SafetyModel) -> None:
        self.p = model.metric.p
        self.w = None if model.metric.weights is None else np.asarray(model.metric.weights,
                                                                      dtype=np.float64)
        self.vectors = model.changes.vectors
        self.small = 1e-6 * self.vectors

    def norms(self, diffs: FloatArray) -> FloatArray:
        scaled = diffs if self.w is None else diffs * self.w
        if self.p == 1.0:
            return np.abs(scaled).sum(axis=-1)
        if self.p == 2.0:
            return np.sqrt((scaled * scaled).sum(axis=-1))
        return np.abs(scaled).max(axis=-1)

    def greedy_sigma(self, state: FloatArray, target: FloatArray,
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
        return Nudge(choice.action, sigma, choice.probability, choice.confidence)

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

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Nothing to prepare."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the action whose expected next state is nearest to eta."""
        omega = self.model.omega
        actions, means = omega.mean_changes()
        if len(actions) == 0:
            return None
        dists = self._geometry.norms(state + means - target)
        action = int(actions[int(dists.argmin())])
        sigma = self._geometry.greedy_sigma(state, target, omega.achievable())
        if sigma is None:
            return Nudge(action, len(self.model.changes.labels) - 1, 0.0, 0.0)
        n = int(omega.transitions[action])
        c = int(omega.counts[action, sigma])
        return Nudge(action, sigma, c / n, wilson_lower_bound(c, n))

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
