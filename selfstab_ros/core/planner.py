"""State-conditioned recovery planning on recorded transitions (no neural network).

Omega's mean change per action is the same everywhere in the state space, so ``lookahead`` cannot
steer a robot whose action effects depend on where it is (a lander's engines push along its tilt).
Two pieces here use the recorded transitions (s, a, s') of a :class:`TransitionStore` instead:

* :class:`LocalModel`: the effect of each action near a state, from its ``k`` nearest recorded
  transitions of that action (in a state space normalised per attribute by the spread of the
  recorded states, within ``radius``), as a ridge-regularised local linear fit
  ``s' - s = c_a + J_a (s - s0) / scale`` (``fit='linear'``) or their mean change
  (``fit='mean'``). ``around(state)`` fits once around one state (the planner's fast path);
  ``predict(states, actions)`` fits around every row (for checks over many states).
* :class:`PlanStrategy` (``'plan'`` in ``make_strategy``): a short-horizon search over every
  sequence of ``horizon`` actions, each held for ``hold`` control steps (the nudge period nu),
  rolled out on the local fit around the current state with numpy over all sequences at once;
  cost = predicted d_Z at the horizon, plus ``path_weight`` times the mean d_Z along the way,
  a penalty for leaving L, and optional per-attribute safety terms (for the lander: angle and
  vertical speed bands). It returns the first action of the cheapest sequence (model predictive
  control: it replans at every nudge) and falls back to ``lookahead`` where there is no local
  data. Two options beyond the one local linear fit:

  - *minimal intervention* (``nominal_margin``): given the nominal command's action
    (``choose_with_nominal``, which the stabilizer calls when it knows it), the nominal is kept,
    no override, when the best sequence that starts with it costs at most ``nominal_margin``
    more than the best of all, or is predicted to end inside Z with no penalty (model
    predictive shielding: override only when the nominal is predicted to do worse);
  - *a nonlinear model* (``refit_depth``): the fit is redone around every predicted state at
    the start of the first ``refit_depth`` planned blocks (the neighbours re-queried there),
    so an action's effect follows the state along the rollout instead of being frozen at its
    start.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import wilson_lower_bound
from selfstab_ros.core.regions import Box, Region
from selfstab_ros.core.strategies import LookaheadStrategy, Nudge, _greedy_sigma
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FITS = ('linear', 'mean')
BETWEEN = ('hold', 'behaviour')
NOMINAL_ROLLOUTS = ('plan', 'behaviour', 'policy')
#: The most action sequences one decision may enumerate (n_actions ** horizon).
MAX_SEQUENCES = 65_536
_CHUNK = 4096
#: Distance between the actions' copies of the state space in the shared KD-tree.
_ACTION_GAP = 1e6


@dataclass(frozen=True)
class LocalFit:
    """Action effects linearised around one state ``center``.

    ``predict(s, a) = clip(s + offset[a] + ((s - center) / scale) @ jacobian[a], low, high)``,
    where ``low``/``high`` are the range of the recorded next states (no extrapolation past
    what was ever seen).

    Attributes:
        center: the state the fit is around.
        scale: the per-attribute normalisation.
        offset: (n_actions, dim) predicted change at ``center``.
        jacobian: (n_actions, dim, dim) change of the change per normalised offset.
        support: (n_actions,) recorded transitions behind each action's fit (0: Omega's mean).
        local: (n_actions,) whether the action's fit is local (enough neighbours).

    """

    center: FloatArray
    scale: FloatArray
    offset: FloatArray
    jacobian: FloatArray
    support: IntArray
    local: NDArray[np.bool_]
    low: FloatArray
    high: FloatArray
    _gain: FloatArray = field(init=False, repr=False, compare=False)
    _bias: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # s + c + ((s - s0) / scale) @ J  ==  s @ (I + J / scale) + (c - (s0 / scale) @ J)
        gain = np.eye(len(self.center))[None] + self.jacobian / self.scale[None, :, None]
        bias = self.offset - np.einsum('d,ade->ae', self.center / self.scale, self.jacobian)
        object.__setattr__(self, '_gain', gain)
        object.__setattr__(self, '_bias', bias)

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return the predicted next state of each (state row, action) pair."""
        z = (states - self.center) / self.scale
        delta = self.offset[actions] + np.einsum('nd,nde->ne', z, self.jacobian[actions])
        out: FloatArray = np.clip(states + delta, self.low, self.high)
        return out

    def step_action(self, states: FloatArray, action: int) -> FloatArray:
        """Step states of shape (n, dim) all under one action (or the behaviour)."""
        out: FloatArray = np.clip(states @ self._gain[action] + self._bias[action],
                                  self.low, self.high)
        return out

    def step_each(self, states: FloatArray) -> FloatArray:
        """Step states of shape (p, n_actions, dim): column a under action a.

        The planner's vectorised step: one batched product for every sequence and action.
        """
        n = states.shape[1]
        # batched matmul over actions: (a, p, d) @ (a, d, d), far faster than an einsum
        nxt = np.matmul(states.transpose(1, 0, 2), self._gain[:n]).transpose(1, 0, 2)
        out: FloatArray = np.clip(nxt + self._bias[:n], self.low, self.high)
        return out


class LocalModel:
    """Action effects near a state from the nearest recorded transitions of each action.

    Args:
        store: the recorded transitions (copied at construction: rebuild to see new ones).
        k: nearest transitions per action and fit.
        radius: only neighbours within this normalised Euclidean distance count.
        min_neighbors: fewer neighbours than this and the action falls back to its global
            mean change (Omega's view, what ``lookahead`` uses).
        ridge: L2 penalty on the slopes of the linear fit, per neighbour.
        fit: ``linear`` (local linear fit) or ``mean`` (mean change of the neighbours).
        scale: per-attribute normalisation; default the spread (std) of the recorded states.
        eps: approximate neighbours: each within (1 + eps) times the true k-th distance
            (0: exact; 1 makes a query at 10^6 transitions about 3x faster).
        trim: robust fits: drop neighbours whose change lies more than ``trim`` robust
            standard deviations (1.4826 MAD) from the neighbours' median in any attribute,
            e.g. pushes inside logged transitions (0: keep all).

    """

    def __init__(self, store: TransitionStore, *, k: int = 32, radius: float = math.inf,
                 min_neighbors: int = 8, ridge: float = 1e-2, fit: str = 'linear',
                 scale: Sequence[float] | None = None, eps: float = 0.0,
                 trim: float = 0.0) -> None:
        """Index the store's transitions per action in the normalised state space."""
        if k < 1:
            raise ConfigError(f'local model k must be >= 1, got {k}')
        if not radius > 0:
            raise ConfigError(f'local model radius must be > 0, got {radius}')
        if not 1 <= min_neighbors <= k:
            raise ConfigError(f'min_neighbors must be in 1..k={k}, got {min_neighbors}')
        if not (ridge >= 0 and math.isfinite(ridge)):
            raise ConfigError(f'ridge must be finite and >= 0, got {ridge}')
        if not (eps >= 0 and math.isfinite(eps)):
            raise ConfigError(f'local model eps must be finite and >= 0, got {eps}')
        self.eps = float(eps)
        if not (trim >= 0 and math.isfinite(trim)):
            raise ConfigError(f'local model trim must be finite and >= 0, got {trim}')
        self.trim = float(trim)
        if fit not in FITS:
            raise ConfigError(f'local model fit must be one of {list(FITS)}, got {fit!r}')
        self.k, self.radius, self.min_neighbors = int(k), float(radius), int(min_neighbors)
        self.ridge, self.fit_kind = float(ridge), fit
        self.dim, self.n_actions = store.dim, store.n_actions
        self.size = len(store)
        self.version = store.version
        states = np.array(store.states, dtype=np.float64)
        next_states = np.array(store.next_states, dtype=np.float64)
        actions = np.array(store.actions, dtype=np.int64)
        if scale is None:
            spread = states.std(axis=0) if len(states) > 1 else np.ones(self.dim)
            self.scale: FloatArray = np.where(spread > 1e-9, spread, 1.0)
        else:
            s = np.asarray(scale, dtype=np.float64)
            if s.shape != (self.dim,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
                raise ConfigError(f'local model scale must be {self.dim} positive values, '
                                  f'got {list(scale)}')
            self.scale = s
        if len(states):
            self.low: FloatArray = np.minimum(states.min(axis=0), next_states.min(axis=0))
            self.high: FloatArray = np.maximum(states.max(axis=0), next_states.max(axis=0))
        else:
            self.low, self.high = np.full(self.dim, -np.inf), np.full(self.dim, np.inf)
        self._states = states
        self._deltas = next_states - states
        self._actions_of = actions
        #: index of the pseudo-action "whatever the recorded behaviour did here" (its fit
        #: uses the nearest transitions of any action: between nudges the nominal policy acts)
        self.behaviour = self.n_actions
        self.mean_delta: FloatArray = np.zeros((self.n_actions + 1, self.dim))
        self.counts: IntArray = np.bincount(actions, minlength=self.n_actions).astype(np.int64)
        for a in range(self.n_actions):
            if self.counts[a]:
                self.mean_delta[a] = self._deltas[actions == a].mean(axis=0)
        if len(states):
            self.mean_delta[self.behaviour] = self._deltas.mean(axis=0)
        self._any_tree: Any = None
        spread = self._deltas.std(axis=0) if len(states) > 1 else np.ones(self.dim)
        self._delta_floor = np.maximum(1e-3 * spread, 1e-12)
        # One tree for all actions: the action is an extra coordinate _ACTION_GAP apart, so a
        # query at (state, a) finds only transitions of action a (one query for every action).
        self._tree: Any = (cKDTree(self._embed(states, actions)) if len(states) else None)
        self._bound = min(self.radius, _ACTION_GAP / 2)

    def _embed(self, states: FloatArray, actions: IntArray) -> FloatArray:
        z = states / self.scale
        out: FloatArray = np.concatenate([z, _ACTION_GAP * actions[:, None].astype(np.float64)],
                                         axis=1)
        return out

    def _neighbors(self, points: FloatArray, actions: IntArray) -> IntArray:
        """Indices (n, k) of each point's nearest transitions of its action; -1 for none."""
        n = len(points)
        out = np.full((n, self.k), -1, dtype=np.int64)
        if self._tree is None or n == 0:
            return out
        k = min(self.k, len(self._states))
        mine = actions < self.behaviour
        for rows in (mine, ~mine):
            if not np.any(rows):
                continue
            if rows is mine:
                tree, query = self._tree, self._embed(points[rows], actions[rows])
            else:
                if self._any_tree is None:
                    self._any_tree = cKDTree(self._states / self.scale)
                tree, query = self._any_tree, points[rows] / self.scale
            dist, idx = tree.query(query, k=k, eps=self.eps, distance_upper_bound=self._bound)
            idx = np.asarray(idx, dtype=np.int64).reshape(-1, k)
            idx[~np.isfinite(np.asarray(dist).reshape(-1, k))] = -1
            out[rows, :k] = idx
        return out

    def _fit(self, centers: FloatArray, actions: IntArray,
             idx: IntArray) -> tuple[FloatArray, FloatArray, IntArray]:
        """Fit offsets (n, dim) and jacobians (n, dim, dim) of each row's action at its center."""
        n, d = len(centers), self.dim
        valid = idx >= 0
        support = valid.sum(axis=1).astype(np.int64)
        offset = self.mean_delta[actions].copy()
        jac = np.zeros((n, d, d))
        ok = support >= self.min_neighbors
        if not np.any(ok):
            return offset, jac, support
        safe_idx = np.where(valid, idx, 0)[ok]
        raw = self._deltas[safe_idx]                           # (m, k, d)
        if self.trim > 0:
            keep = valid[ok] & self._inliers(raw, valid[ok])
            trimmed = keep.sum(axis=1)
            enough = trimmed >= self.min_neighbors
            rows = np.flatnonzero(ok)
            ok[rows[~enough]] = False
            support[rows] = trimmed
            safe_idx, raw, keep = safe_idx[enough], raw[enough], keep[enough]
            if not np.any(ok):
                return offset, jac, support
            w = keep.astype(np.float64)
        else:
            w = valid[ok].astype(np.float64)                   # (m, k)
        y = raw * w[..., None]
        if self.fit_kind == 'mean':
            offset[ok] = y.sum(axis=1) / support[ok][:, None]
            return offset, jac, support
        z = (self._states[safe_idx] - centers[ok][:, None, :]) / self.scale  # (m, k, d)
        phi = np.concatenate([w[..., None], z * w[..., None]], axis=2)
        gram = np.einsum('mki,mkj->mij', phi, phi)
        reg = np.full(d + 1, self.ridge)
        reg[0] = 1e-9
        gram += reg * support[ok][:, None, None].astype(np.float64) * np.eye(d + 1)
        rhs = np.einsum('mki,mkj->mij', phi, y)
        coef = np.linalg.solve(gram, rhs)                      # (m, d+1, d)
        offset[ok] = coef[:, 0, :]
        jac[ok] = coef[:, 1:, :]
        return offset, jac, support

    def _inliers(self, raw: FloatArray, valid: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Neighbours whose change is within ``trim`` robust deviations of their median.

        A push recorded inside a transition (a change no action made) is far out in some
        attribute; the median and the median absolute deviation (MAD) over the neighbours are
        not moved by a few of them.
        """
        masked = np.where(valid[..., None], raw, np.nan)
        med = np.nanmedian(masked, axis=1, keepdims=True)
        dev = np.abs(raw - med)
        mad = np.nanmedian(np.where(valid[..., None], dev, np.nan), axis=1, keepdims=True)
        bound = self.trim * np.maximum(1.4826 * mad, self._delta_floor)
        inside: NDArray[np.bool_] = np.all(dev <= bound, axis=2)
        return inside

    def around(self, state: Any, *, behaviour: bool = False) -> LocalFit:
        """Fit every action's effect once around ``state`` (and the behaviour's, if asked)."""
        s = as_state(state, self.dim)
        n = self.n_actions + (1 if behaviour else 0)
        centers = np.broadcast_to(s, (n, self.dim))
        acts = np.arange(n, dtype=np.int64)
        offsets, jacs, support = self._fit(centers, acts, self._neighbors(centers, acts))
        return LocalFit(s.copy(), self.scale, offsets, jacs, support,
                        support >= self.min_neighbors, self.low, self.high)

    def gains_around(self, states: FloatArray, *, behaviour: bool = False
                     ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Fit every action around each row of ``states`` (shape (m, dim)).

        Returns ``(gain, bias, local)`` of shapes (m, n, dim, dim), (m, n, dim), (m, n) with
        ``n = n_actions (+ 1 for the behaviour)``: the prediction of action a from row i's fit
        is ``clip(s @ gain[i, a] + bias[i, a], low, high)`` (as :class:`LocalFit`).
        """
        m, d = len(states), self.dim
        n = self.n_actions + (1 if behaviour else 0)
        centers = np.repeat(states, n, axis=0)
        acts = np.tile(np.arange(n, dtype=np.int64), m)
        offsets, jacs, support = self._fit(centers, acts, self._neighbors(centers, acts))
        jacs = jacs.reshape(m, n, d, d)
        gain: FloatArray = np.eye(d)[None, None] + jacs / self.scale[None, None, :, None]
        bias: FloatArray = offsets.reshape(m, n, d) - np.einsum(
            'md,mnde->mne', states / self.scale, jacs)
        local: NDArray[np.bool_] = (support >= self.min_neighbors).reshape(m, n)
        return gain, bias, local

    def predict(self, states: Any, actions: Any) -> FloatArray:
        """Return the predicted next state of each (state, action) row, fitted at each row.

        A row whose action has fewer than ``min_neighbors`` recorded transitions nearby
        gets that action's global mean change (see :meth:`support`).
        """
        s = as_states(states, self.dim)
        a = self._actions(actions, len(s))
        out = np.empty_like(s)
        for start in range(0, len(s), _CHUNK):
            sl = slice(start, start + _CHUNK)
            offset, _, _ = self._fit(s[sl], a[sl], self._neighbors(s[sl], a[sl]))
            out[sl] = s[sl] + offset
        clipped: FloatArray = np.clip(out, self.low, self.high)
        return clipped

    def support(self, states: Any, actions: Any) -> IntArray:
        """Return how many recorded transitions lie behind each row's prediction."""
        s = as_states(states, self.dim)
        a = self._actions(actions, len(s))
        out: IntArray = (self._neighbors(s, a) >= 0).sum(axis=1).astype(np.int64)
        return out

    def _actions(self, actions: Any, n: int) -> IntArray:
        a = np.asarray(actions)
        if a.ndim == 0:
            a = np.full(n, int(a))
        if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer):
            raise InvalidInputError(f'actions must be {n} integers, got shape {a.shape}')
        a = a.astype(np.int64)
        if n and (a.min() < 0 or a.max() > self.behaviour):
            raise InvalidInputError(f'action indices outside 0..{self.n_actions - 1} (and '
                                    f'{self.behaviour}: the recorded behaviour)')
        return a


class NominalModel:
    """A model of the nominal policy: its action at a state from its recorded (state, action).

    A bounded ring buffer of the most recent ``capacity`` pairs the supervisor saw (every
    control step, inside Z too); the action predicted at a state is the majority of the
    actions of its ``k`` nearest recorded pairs (in the state space normalised by ``scale``;
    ties go to the nearer pairs' action). The KD-tree is rebuilt only when ``rebuild_every``
    pairs were added since the last build (or the scale changed), at the next prediction.

    Args:
        dim: state dimension.
        n_actions: number of actions (a recorded action outside 0..n_actions-1 is ignored).
        capacity: the most pairs kept (the oldest are overwritten).
        k: nearest pairs per prediction.
        rebuild_every: additions between two KD-tree builds.

    """

    def __init__(self, dim: int, n_actions: int, *, capacity: int = 20_000, k: int = 5,
                 rebuild_every: int = 1000) -> None:
        """Allocate the buffer; nothing is recorded yet."""
        if capacity < 1 or k < 1 or rebuild_every < 1:
            raise ConfigError(f'nominal model capacity, k and rebuild_every must be >= 1, '
                              f'got {capacity}, {k}, {rebuild_every}')
        self.dim, self.n_actions = int(dim), int(n_actions)
        self.capacity, self.k, self.rebuild_every = int(capacity), int(k), int(rebuild_every)
        self._states: FloatArray = np.zeros((self.capacity, self.dim))
        self._actions: IntArray = np.zeros(self.capacity, dtype=np.int64)
        self._size = 0
        self._next = 0
        self._added_since_build = 0
        self._tree: Any = None
        self._tree_actions: IntArray = np.zeros(0, dtype=np.int64)
        self._tree_scale: FloatArray | None = None
        self.builds = 0

    def __len__(self) -> int:
        """Return the number of pairs held (at most ``capacity``)."""
        return self._size

    def record(self, state: Any, action: int) -> None:
        """Record that the nominal policy chose ``action`` at ``state`` (O(1), no rebuild)."""
        if not 0 <= action < self.n_actions:
            return
        self._states[self._next] = state
        self._actions[self._next] = action
        self._next = (self._next + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        self._added_since_build += 1

    def ready(self) -> bool:
        """Return whether at least ``k`` pairs are recorded (a prediction needs them)."""
        return self._size >= self.k

    def _build(self, scale: FloatArray) -> None:
        n = self._size
        self._tree = cKDTree(self._states[:n] / scale)
        self._tree_actions = self._actions[:n].copy()
        self._tree_scale = scale.copy()
        self._added_since_build = 0
        self.builds += 1

    def predict(self, states: Any, scale: FloatArray | Sequence[float] | None = None
                ) -> IntArray:
        """Return the predicted nominal action at each state row (majority of the k nearest).

        ``scale``: per-attribute normalisation (default the recorded states' spread).

        Raises:
            InvalidInputError: when fewer than ``k`` pairs are recorded.

        """
        if not self.ready():
            raise InvalidInputError(f'nominal model holds {self._size} pairs, needs k={self.k}')
        pts = as_states(states, self.dim)
        due = self._tree is None or self._added_since_build >= self.rebuild_every
        if scale is not None:
            sc: FloatArray = np.asarray(scale, dtype=np.float64)
        elif due or self._tree_scale is None:
            spread = self._states[:self._size].std(axis=0)  # fixed until the next build
            sc = np.where(spread > 1e-9, spread, 1.0)
        else:
            sc = self._tree_scale
        if due or self._tree_scale is None or not np.array_equal(sc, self._tree_scale):
            self._build(sc)
        k = min(self.k, len(self._tree_actions))
        _, idx = self._tree.query(pts / sc, k=k)
        idx = np.asarray(idx, dtype=np.int64).reshape(len(pts), k)
        votes = np.zeros((len(pts), self.n_actions))
        # one vote each, plus a tie-break below one vote that favours the nearer pairs
        weights = 1.0 + (k - np.arange(k)) / (k * (k + 1.0))
        np.add.at(votes, (np.arange(len(pts))[:, None], self._tree_actions[idx]), weights)
        out: IntArray = np.argmax(votes, axis=1).astype(np.int64)
        return out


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


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :class:`PlanStrategy`.

    Attributes:
        horizon: planned decisions; every sequence of that many actions is tried.
        hold: control steps each planned action is held (set it to the nudge period nu).
        k, radius, min_neighbors, ridge, fit, eps, trim: of the :class:`LocalModel`.
        path_weight: weight of the mean predicted d_Z along the sequence; > 0 makes the
            planner prefer getting back sooner (with 0 it may put the recovery off forever).
        illegitimate_penalty: cost of a predicted state outside L (plus this times how far).
        safety_terms: extra per-attribute costs, summed over the predicted steps.
        rebuild_growth: rebuild the local model when the store grew by this factor.
        between: what the model predicts for the ``hold - 1`` steps after each nudge:
            ``hold`` (the nudge is held, a hold command) or ``behaviour`` (what the recorded
            transitions near the state did, whatever their action: the nominal policy acting
            between nudges, as the supervisor's ``between_nudges: nominal`` does).
        tail: after the horizon, this many more steps of ``behaviour`` before d_Z is read
            (where the sequence leaves the robot heading, not only where it is).
        nominal_margin: minimal intervention (None: off, every nudge step overrides): keep
            the nominal command when the best sequence that starts with its action costs at
            most this much more than the best sequence, or ends inside Z with no penalty.
        nominal_rollout: how the nominal is predicted for ``nominal_margin``: ``plan`` (its
            action for one block, then the best sequence after it) or ``behaviour`` (its
            action for one block, then what the recorded transitions near each predicted
            state did: the nominal policy going on, when the store recorded it) or
            ``policy`` (its action for one block, then the actions a :class:`NominalModel`
            of the nominal policy predicts at each predicted state: model predictive
            shielding with a learned model of the policy; ``behaviour`` until it holds
            ``policy_k`` pairs).
        policy_capacity, policy_k, policy_rebuild: the :class:`NominalModel`'s capacity,
            k and rebuild interval (``nominal_rollout: policy`` only).
        refit_depth: refit the local model around every predicted state at the start of the
            first ``refit_depth`` blocks after the first (0: one fit around the current
            state for the whole rollout; 1 costs n_actions more fits per decision).
        nominal_progress: keep the nominal only when its rollout is predicted to end closer
            to Z than the current state (or inside it): a nominal hovering outside is not
            kept for ever however small the margin.

    """

    horizon: int = 5
    hold: int = 1
    k: int = 32
    radius: float = math.inf
    min_neighbors: int = 8
    ridge: float = 1e-2
    fit: str = 'linear'
    eps: float = 0.0
    trim: float = 0.0
    path_weight: float = 0.5
    illegitimate_penalty: float = 1000.0
    safety_terms: tuple[SafetyTerm, ...] = field(default=())
    rebuild_growth: float = 1.1
    between: str = 'hold'
    tail: int = 0
    nominal_margin: float | None = None
    nominal_rollout: str = 'plan'
    refit_depth: int = 0
    policy_capacity: int = 20_000
    policy_k: int = 5
    policy_rebuild: int = 1000
    nominal_progress: bool = False

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.hold < 1:
            raise ConfigError(f'planner horizon and hold must be >= 1, got {self.horizon}, '
                              f'{self.hold}')
        for name in ('path_weight', 'illegitimate_penalty'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f'planner {name} must be finite and >= 0, got {value}')
        if self.between not in BETWEEN:
            raise ConfigError(f'planner between must be one of {list(BETWEEN)}, '
                              f'got {self.between!r}')
        if self.tail < 0:
            raise ConfigError(f'planner tail must be >= 0, got {self.tail}')
        if self.nominal_margin is not None and not (
                self.nominal_margin >= 0 and math.isfinite(self.nominal_margin)):
            raise ConfigError(f'planner nominal_margin must be finite and >= 0 (or None), '
                              f'got {self.nominal_margin}')
        if self.nominal_rollout not in NOMINAL_ROLLOUTS:
            raise ConfigError(f'planner nominal_rollout must be one of {list(NOMINAL_ROLLOUTS)}, '
                              f'got {self.nominal_rollout!r}')
        if not 0 <= self.refit_depth < self.horizon:
            raise ConfigError(f'planner refit_depth must be in 0..horizon-1={self.horizon - 1}, '
                              f'got {self.refit_depth}')
        if min(self.policy_capacity, self.policy_k, self.policy_rebuild) < 1:
            raise ConfigError(f'planner policy_capacity, policy_k and policy_rebuild must be '
                              f'>= 1, got {self.policy_capacity}, {self.policy_k}, '
                              f'{self.policy_rebuild}')
        if not self.rebuild_growth >= 1.0:
            raise ConfigError(f'rebuild_growth must be >= 1, got {self.rebuild_growth}')
        terms = tuple(t if isinstance(t, SafetyTerm) else SafetyTerm.from_dict(t)
                      for t in self.safety_terms)
        object.__setattr__(self, 'safety_terms', terms)


@dataclass(frozen=True)
class Plan:
    """The last decision's search result (diagnostics and tests).

    Attributes:
        actions: the cheapest sequence.
        cost: its cost.
        terminal_distance: its predicted d_Z at the horizon.
        local: whether every action's fit was local (False: some used Omega's mean).
        nominal: the nominal's action when it was given, else None.
        nominal_cost: the cost of the best sequence starting with it (nan without one).
        kept_nominal: the nominal was kept (minimal intervention), not overridden.

    """

    actions: tuple[int, ...]
    cost: float
    terminal_distance: float
    local: bool
    nominal: int | None = None
    nominal_cost: float = math.nan
    kept_nominal: bool = False


class PlanCost:
    """What a predicted state costs the planner: d_Z, leaving L and the safety terms.

    Regions and terms are kept as (dims, low, high, weights) arrays, the vectorised cost path;
    a Z or L that is no Box is asked row by row.

    Raises:
        ConfigError: a safety term names an attribute the model does not have.

    """

    def __init__(self, model: SafetyModel, config: PlannerConfig) -> None:
        """Check the safety terms against the model's attributes and precompute the columns."""
        names = list(model.state_names)
        for term in config.safety_terms:
            if term.attribute not in names:
                raise ConfigError(f'safety term attribute {term.attribute!r} is not one of '
                                  f'{names}')
        self.model = model
        self.illegitimate_penalty = config.illegitimate_penalty
        self._terms = _columns([names.index(t.attribute) for t in config.safety_terms],
                               [t.low for t in config.safety_terms],
                               [t.high for t in config.safety_terms],
                               [t.weight for t in config.safety_terms])
        self._safe_box = _box_columns(model.safe, model.metric, weighted=True)
        self._legit_box = _box_columns(model.legitimate, model.metric, weighted=False)

    def distance_to_safety(self, states: FloatArray) -> FloatArray:
        """d_Z of each row (vectorised for a Box Z, over the dimensions the metric weighs)."""
        if self._safe_box is not None:
            dims, low, high, weights = self._safe_box
            v = states[:, dims]
            excess = np.maximum(np.maximum(low - v, v - high), 0.0) * weights
            p = self.model.metric.p
            if p == 1.0:
                out: FloatArray = excess.sum(axis=1)
            elif p == 2.0:
                out = np.sqrt((excess * excess).sum(axis=1))
            else:
                out = excess.max(axis=1, initial=0.0)
            return out
        safe, metric = self.model.safe, self.model.metric
        return np.fromiter((safe.distance(s, metric) for s in states), dtype=np.float64,
                           count=len(states))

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


class PlanStrategy:
    """Short-horizon recovery planning on a local model of the recorded transitions.

    Args:
        model: the safety model (Z, L, metric, Omega for the fallback and diagnostics).
        transitions: the recorded transitions; default ``model.transitions`` when the model
            carries them. Without any, every choice is ``lookahead``'s.
        config: planner parameters; keyword ``options`` override its fields (``horizon=3``),
            ``safety_terms`` may be given as mappings.

    """

    name = 'plan'

    def __init__(self, model: SafetyModel, *, transitions: TransitionStore | None = None,
                 config: PlannerConfig | None = None, **options: Any) -> None:
        """Bind to the model and the store; the local model is built at the first decision."""
        cfg = config or PlannerConfig()
        if options:
            cfg = replace(cfg, **options)
        self.config = cfg
        self.model = model
        self._store = transitions
        self._fallback = LookaheadStrategy(model)
        n_actions = len(model.actions)
        if n_actions ** cfg.horizon > MAX_SEQUENCES:
            raise ConfigError(f'{n_actions} actions over horizon {cfg.horizon} are '
                              f'{n_actions ** cfg.horizon} sequences; at most {MAX_SEQUENCES}')
        self.cost = PlanCost(model, cfg)
        self._distance_to_safety = self.cost.distance_to_safety
        self._penalties = self.cost.penalties
        self._local: LocalModel | None = None
        self._stale = False
        self.last_plan: Plan | None = None
        self.fallbacks = 0
        self.decisions = 0
        self.kept = 0
        #: the model of the nominal policy (``nominal_rollout: policy``), else None
        self.nominal_model: NominalModel | None = (
            NominalModel(model.dim, n_actions, capacity=cfg.policy_capacity, k=cfg.policy_k,
                         rebuild_every=cfg.policy_rebuild)
            if cfg.nominal_rollout == 'policy' and cfg.nominal_margin is not None else None)

    @property
    def records_nominal(self) -> bool:
        """Whether :meth:`record_nominal` learns anything (a model of the nominal is kept)."""
        return self.nominal_model is not None

    def record_nominal(self, state: FloatArray, nominal: int) -> None:
        """Record the nominal policy's action at a state (the stabilizer calls it every step)."""
        if self.nominal_model is not None:
            self.nominal_model.record(state, nominal)

    @property
    def transitions(self) -> TransitionStore | None:
        """The store planned on (the explicit one, else the model's, else None)."""
        if self._store is not None:
            return self._store
        store = getattr(self.model, 'transitions', None)
        return store if isinstance(store, TransitionStore) else None

    def local_model(self) -> LocalModel | None:
        """Return the local model, (re)built when the store is new or grew enough."""
        store = self.transitions
        if store is None or len(store) == 0:
            self._local = None
            return None
        local = self._local
        stale = self._stale and local is not None and store.version != local.version
        if (local is None or stale or len(store) > local.size * self.config.rebuild_growth
                or len(store) < local.size):
            c = self.config
            local = LocalModel(store, k=c.k, radius=c.radius, min_neighbors=c.min_neighbors,
                               ridge=c.ridge, fit=c.fit, eps=c.eps, trim=c.trim)
            self._local = local
        self._stale = False
        return local

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Build the local model now rather than at the first nudge."""
        self.local_model()

    def refresh(self) -> None:
        """Rebuild the local model at the next use if the store changed since it was built.

        (Building it over 10^6 transitions takes seconds, so an unchanged store is kept.)
        """
        self._stale = True

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """Planning replans from the observed state at every nudge; nothing to learn here."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the first action of the cheapest planned sequence (lookahead without data)."""
        return self._choose(state, target, None)

    def choose_with_nominal(self, state: FloatArray, target: FloatArray,
                            nominal: int) -> Nudge | None:
        """As :meth:`choose`, but keep the nominal's action when it is as good (see the config).

        With ``nominal_margin`` None, or an action index outside the model's, this is
        :meth:`choose`.
        """
        if (self.config.nominal_margin is None
                or not 0 <= nominal < len(self.model.actions)):
            return self._choose(state, target, None)
        return self._choose(state, target, int(nominal))

    def _choose(self, state: FloatArray, target: FloatArray,
                nominal: int | None) -> Nudge | None:
        self.decisions += 1
        local = self.local_model()
        cfg = self.config
        behaviour = (cfg.between == 'behaviour' or cfg.tail > 0
                     or (nominal is not None and cfg.nominal_rollout != 'plan'))
        fit = local.around(state, behaviour=behaviour) if local is not None else None
        n_actions = len(self.model.actions)
        if fit is None or not np.any(fit.local[:n_actions]):
            self.fallbacks += 1
            self.last_plan = None
            return self._fallback.choose(state, target)
        s = np.asarray(state, dtype=np.float64)
        if cfg.refit_depth > 0 and local is not None:
            costs, terminal, running = self._rollout_refit(local, fit, s)
        else:
            costs, terminal, running = self._rollout(fit, s)
        best = int(np.argmin(costs))
        horizon = cfg.horizon
        digits = tuple(int(best // n_actions ** (horizon - 1 - h)) % n_actions
                       for h in range(horizon))
        if nominal is None:
            self.last_plan = Plan(digits, float(costs[best]), float(terminal[best]),
                                  bool(np.all(fit.local)))
            return self._nudge(digits[0], state, target)
        # sequences whose first action is the nominal's: one contiguous block of indices
        block = n_actions ** (horizon - 1)
        mine = slice(nominal * block, (nominal + 1) * block)
        policy = self.nominal_model
        if cfg.nominal_rollout == 'policy' and policy is not None and policy.ready():
            scale = local.scale if local is not None else None
            own_cost, own_terminal, own_running = self._nominal_then_behaviour(
                fit, s, nominal, policy=policy, scale=scale)
        elif cfg.nominal_rollout != 'plan':
            own_cost, own_terminal, own_running = self._nominal_then_behaviour(fit, s, nominal)
        else:
            own = nominal * block + int(np.argmin(costs[mine]))
            own_cost, own_terminal, own_running = costs[own], terminal[own], running[own]
        keep = self._keeps(s, float(costs[best]), float(own_cost), float(own_terminal),
                           float(own_running))
        self.last_plan = Plan(digits, float(costs[best]), float(terminal[best]),
                              bool(np.all(fit.local)), nominal, float(own_cost), keep)
        if not keep:
            return self._nudge(digits[0], state, target)
        self.kept += 1
        return replace(self._nudge(nominal, state, target), keeps_nominal=True)

    def _keeps(self, state: FloatArray, best: float, cost: float, terminal: float,
               running: float) -> bool:
        """Whether the nominal (cost, terminal d_Z, penalties of its rollout) is kept."""
        if terminal <= 0.0 and running <= 0.0:
            return True  # predicted back inside Z, nothing unsafe on the way
        cfg = self.config
        if cost > best + (cfg.nominal_margin or 0.0):
            return False
        return not cfg.nominal_progress or terminal < float(
            self._distance_to_safety(state[None, :])[0])

    def _rollout(self, fit: LocalFit, state: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Roll every sequence out as a tree (shared prefixes computed once); return costs.

        Level h holds n_actions ** h states; each is expanded into one child per action, and
        the child is stepped ``hold`` times (its action, then ``between``). Sequence index i
        has first action i // n_actions ** (horizon - 1).
        """
        n_actions, cfg = len(self.model.actions), self.config
        dim = len(state)
        behaviour = n_actions  # the fit's extra row, when asked for
        states = state[None, :]
        acc = _Accrued(self.cost)

        for _ in range(cfg.horizon):
            children = np.broadcast_to(states[:, None, :], (len(states), n_actions, dim))
            acc.branch(n_actions)
            children = fit.step_each(children)
            acc.add(children.reshape(-1, dim))
            for _ in range(cfg.hold - 1):
                if cfg.between == 'hold':
                    children = fit.step_each(children)
                else:
                    children = fit.step_action(children.reshape(-1, dim), behaviour).reshape(
                        children.shape)
                acc.add(children.reshape(-1, dim))
            states = children.reshape(-1, dim)
        for _ in range(cfg.tail):
            states = fit.step_action(states, behaviour)
            acc.add(states)
        return acc.result(states, cfg.path_weight, cfg.horizon * cfg.hold + cfg.tail)

    def _nominal_then_behaviour(self, fit: LocalFit, state: FloatArray, nominal: int, *,
                                policy: NominalModel | None = None,
                                scale: FloatArray | None = None
                                ) -> tuple[float, float, float]:
        """Cost, terminal d_Z and penalties of: the nominal for one block, then the behaviour.

        With ``policy``, "the behaviour" is the action the model of the nominal policy
        predicts at each predicted state (else the recorded transitions' behaviour). The same
        cost as a planned sequence's (the same number of steps), so the two compare.
        """
        cfg = self.config
        behaviour = len(self.model.actions)
        s = state[None, :]
        path, running = 0.0, 0.0
        steps = cfg.horizon * cfg.hold + cfg.tail
        for step in range(steps):
            if step < cfg.hold:
                action = nominal
            elif policy is not None:
                action = int(policy.predict(s, scale)[0])
            else:
                action = behaviour
            s = fit.step_action(s, action)
            path += float(self._distance_to_safety(s)[0])
            running += float(self._penalties(s)[0])
        terminal = float(self._distance_to_safety(s)[0])
        return terminal + cfg.path_weight * path / steps + running, terminal, running

    def _rollout_refit(self, local: LocalModel, fit: LocalFit, state: FloatArray
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`_rollout` with the fit redone around each node's state (``refit_depth``).

        Every node of the search tree carries the index of the fit it steps with: the fit
        around the current state at level 0, around its own predicted state at levels
        1..refit_depth, its ancestor's below that.
        """
        n_actions, cfg = len(self.model.actions), self.config
        dim = len(state)
        behaviour = len(fit.offset) > n_actions  # refits carry the rows the first fit has
        gains, biases = fit._gain[None], fit._bias[None]
        node_fit = np.zeros(1, dtype=np.int64)
        low, high = fit.low, fit.high
        states = state[None, :]
        acc = _Accrued(self.cost)

        def step(children: FloatArray, g: FloatArray, b: FloatArray) -> FloatArray:
            out: FloatArray = np.clip(np.einsum('pad,pade->pae', children, g) + b, low, high)
            return out

        for level in range(cfg.horizon):
            if 1 <= level <= cfg.refit_depth:
                parent_g, parent_b = gains[node_fit], biases[node_fit]
                new_g, new_b, ok = local.gains_around(states, behaviour=behaviour)
                # an action without local data around a node keeps its parent's fit
                gains = np.where(ok[..., None, None], new_g, parent_g)
                biases = np.where(ok[..., None], new_b, parent_b)
                node_fit = np.arange(len(states), dtype=np.int64)
            g_all, b_all = gains[node_fit], biases[node_fit]
            g, b = g_all[:, :n_actions], b_all[:, :n_actions]
            children = np.broadcast_to(states[:, None, :], (len(states), n_actions, dim))
            acc.branch(n_actions)
            children = step(children, g, b)
            acc.add(children.reshape(-1, dim))
            if cfg.hold > 1 and cfg.between == 'behaviour':
                g = np.broadcast_to(g_all[:, n_actions:n_actions + 1], g.shape)
                b = np.broadcast_to(b_all[:, n_actions:n_actions + 1], b.shape)
            for _ in range(cfg.hold - 1):
                children = step(children, g, b)
                acc.add(children.reshape(-1, dim))
            node_fit = np.repeat(node_fit, n_actions)  # a child steps with its parent's fit
            states = children.reshape(-1, dim)
        g_all, b_all = gains[node_fit], biases[node_fit]
        for _ in range(cfg.tail):
            states = np.clip(np.einsum('pd,pde->pe', states, g_all[:, n_actions])
                             + b_all[:, n_actions], low, high)
            acc.add(states)
        return acc.result(states, cfg.path_weight, cfg.horizon * cfg.hold + cfg.tail)

    def _nudge(self, action: int, state: FloatArray, target: FloatArray) -> Nudge:
        omega = self.model.omega
        sigma = _greedy_sigma(self.model, state, target, omega.achievable())
        n = int(omega.transitions[action])
        if sigma is None or n == 0:
            return Nudge(action, len(self.model.changes.labels) - 1, 0.0, 0.0)
        c = int(omega.counts[action, sigma])
        return Nudge(action, sigma, c / n, wilson_lower_bound(c, n))


Columns = tuple[IntArray, FloatArray, FloatArray, FloatArray]


def _columns(dims: Sequence[int], low: Sequence[float], high: Sequence[float],
             weights: Sequence[float]) -> Columns | None:
    if not len(dims):
        return None
    return (np.asarray(dims, dtype=np.int64), np.asarray(low, dtype=np.float64),
            np.asarray(high, dtype=np.float64), np.asarray(weights, dtype=np.float64))


def _box_columns(region: Region, metric: Metric, *, weighted: bool) -> Columns | None:
    """A Box's bounded dimensions (with nonzero metric weight, if ``weighted``), else None.

    A Box with no such dimension gives empty columns (distance 0 everywhere); another region
    gives None (the slow per-state path).
    """
    if not isinstance(region, Box):
        return None
    low, high = np.asarray(region.low), np.asarray(region.high)
    w = np.ones(len(low)) if not weighted or metric.weights is None else np.asarray(
        metric.weights, dtype=np.float64)
    keep = (np.isfinite(low) | np.isfinite(high)) & (w > 0)
    dims = np.flatnonzero(keep).astype(np.int64)
    return dims, low[dims], high[dims], w[dims]
