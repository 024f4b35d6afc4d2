"""The effect of each action near a state, from the nearest recorded transitions of it."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FITS = ('linear', 'mean')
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

