"""Learned dynamics: what each action does near a state, from the recorded transitions.

One model serves the planner (``plan``), the value strategy (``value``), the recoverability
check and the learning report. :class:`LearnedDynamics` finds the ``k`` nearest recorded
transitions of an action in a *feature space* and fits the change of the state there (a
ridge-regularised local linear fit, or their mean). What the features are comes from the
model spec's optional ``dynamics:`` key (:class:`DynamicsSpec`):

* ``depends_on``: the attributes the change depends on. A mobile base's motion depends on its
  heading and velocities, not on where it is, so ``depends_on: [yaw, v, w]`` lets transitions
  recorded inside Z predict recoveries outside it. Without the key: every attribute;
* ``angles``: attributes that wrap (a heading in radians). They enter the features as
  (cos, sin), their recorded changes are wrapped to [-pi, pi) (a turn across +-pi is a small
  turn, not a jump of 2 pi) and predicted angles are wrapped back;
* ``body_frame: {position: [x, y], heading: yaw}``: position changes are learned in the robot's
  own frame and rotated back for the prediction, so a turn recorded facing east informs one
  facing north (the heading then need not be in ``depends_on``);
* ``scale``: the feature unit per attribute (default: the recorded states' spread; angles 1);
  ``neighbors`` (k), ``radius`` (in feature units) and ``min_support``: a query whose action
  has fewer than ``min_support`` recorded transitions within ``radius`` is *unknown*
  (:meth:`LearnedDynamics.query` says so; the check counts it as not recovered).

Predictions are never clipped into the range of the recorded states. The model is
dimension-agnostic: the lander's 8-D state works the same way as a base's 5-D one.

Both fits of the machinery meet :class:`Dynamics` (``predict``, ``known``, ``support``): this
local one, and the global one of :mod:`selfstab_ros.core.dynamics_global` (one ridge fit per
action over the whole record in the same spec's feature space: a matrix product per
prediction, for planners that roll out hundreds of steps per decision).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.dynamics_spec import DYNAMICS_KEYS, DynamicsSpec, wrap
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.core.validation import as_action_rows, as_state, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = ['DYNAMICS_KEYS', 'FITS', 'Dynamics', 'DynamicsQuery', 'DynamicsSpec',
           'LearnedDynamics', 'LocalFit', 'wrap']


FITS = ('linear', 'mean')
_CHUNK = 4096
#: Distance between the actions' copies of the feature space in the shared KD-tree.
_ACTION_GAP = 1e6


@runtime_checkable
class Dynamics(Protocol):
    """A learned one-step model of (state, action) rows: what the planners and checks use."""

    n_actions: int

    def predict(self, states: Any, actions: Any) -> FloatArray:
        """Return the predicted next states, one row per (state, action) row."""
        ...

    def known(self, states: Any, actions: Any) -> BoolArray:
        """Return whether the record supports each row (no data near it: False)."""
        ...

    def support(self, states: Any, actions: Any) -> IntArray:
        """Return how many recorded transitions lie behind each row's prediction."""
        ...


@dataclass(frozen=True)
class DynamicsQuery:
    """The answer for (state, action) rows.

    Attributes:
        next_states: predicted next states (n, dim), angles wrapped; an unknown row holds the
            action's mean change (finite, not to be trusted: see ``known``).
        known: whether ``min_support`` recorded transitions of the action lie within radius.
        support: how many of the ``k`` nearest transitions lie within radius.
        distance: feature distance to the nearest such transition (inf: none within radius).

    """

    next_states: FloatArray
    known: BoolArray
    support: IntArray
    distance: FloatArray


@dataclass(frozen=True)
class LocalFit:
    """Every action's effect linearised around one state ``center`` (the planner's fast path).

    ``predict(s, a) = s + offset[a] + (s - center) @ jacobian[a]``: the first-order expansion
    of :meth:`LearnedDynamics.predict` at ``center`` (angles are not wrapped here). Nothing is
    clipped.

    Attributes:
        center: the state the fit is around.
        offset: (n, dim) predicted change at ``center`` per action (and the behaviour).
        jacobian: (n, dim, dim): ``jacobian[a][i, j]`` is d(change_j) / d(state_i).
        support: (n,) recorded transitions behind each action's fit.
        local: (n,) whether the action's fit has support (False: its mean change).

    """

    center: FloatArray
    offset: FloatArray
    jacobian: FloatArray
    support: IntArray
    local: BoolArray
    _gain: FloatArray = field(init=False, repr=False, compare=False)
    _bias: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # s + c + (s - s0) @ J  ==  s @ (I + J) + (c - s0 @ J)
        gain = np.eye(len(self.center))[None] + self.jacobian
        bias = self.offset - np.einsum('d,ade->ae', self.center, self.jacobian)
        object.__setattr__(self, '_gain', gain)
        object.__setattr__(self, '_bias', bias)

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return the predicted next state of each (state row, action) pair."""
        delta = self.offset[actions] + np.einsum('nd,nde->ne', states - self.center,
                                                 self.jacobian[actions])
        out: FloatArray = states + delta
        return out

    def step_action(self, states: FloatArray, action: int) -> FloatArray:
        """Step states of shape (n, dim) all under one action (or the behaviour)."""
        out: FloatArray = states @ self._gain[action] + self._bias[action]
        return out

    def step_each(self, states: FloatArray) -> FloatArray:
        """Step states of shape (p, n_actions, dim): column a under action a."""
        n = states.shape[1]
        nxt = np.matmul(states.transpose(1, 0, 2), self._gain[:n]).transpose(1, 0, 2)
        out: FloatArray = nxt + self._bias[:n]
        return out


class LearnedDynamics:
    """``s' = s + f(features(s), a)`` fitted on the nearest recorded transitions of ``a``.

    Args:
        store: the recorded transitions (copied: rebuild to see new ones).
        spec: the feature space (:class:`DynamicsSpec`); default: every attribute.
        k: nearest transitions per action and query.
        radius: only neighbours within this feature distance count.
        min_support: fewer of them and the query is unknown; its prediction is the action's
            mean change (what ``lookahead`` believes everywhere).
        ridge: L2 penalty on the slopes of the linear fit, per neighbour.
        fit: ``linear`` (local linear fit) or ``mean`` (the neighbours' mean change).
        scale: per-attribute feature units for the attributes the spec gives none (default:
            the recorded states' spread).
        eps: approximate neighbours, each within (1 + eps) times the true distance (0: exact).
        trim: robust fits: drop neighbours whose change lies more than ``trim`` robust
            standard deviations (1.4826 MAD) from the neighbours' median (0: keep all).

    """

    def __init__(self, store: TransitionStore, spec: DynamicsSpec | None = None, *,
                 k: int = 32, radius: float = math.inf, min_support: int = 8,
                 ridge: float = 1e-2, fit: str = 'linear', scale: Sequence[float] | None = None,
                 eps: float = 0.0, trim: float = 0.0) -> None:
        """Index the store's transitions per action in the feature space."""
        spec = spec or DynamicsSpec.everything(tuple(f'x{i}' for i in range(store.dim)))
        if spec.dim != store.dim:
            raise ConfigError(f'the dynamics spec has {spec.dim} attributes, the transitions '
                              f'{store.dim}')
        _check_options(k, radius, min_support, ridge, fit, eps, trim)
        self.spec = spec
        self.k, self.radius, self.min_support = int(k), float(radius), int(min_support)
        self.ridge, self.fit_kind = float(ridge), fit
        self.eps, self.trim = float(eps), float(trim)
        self.dim, self.n_actions = store.dim, store.n_actions
        self.size = len(store)
        self.version = store.version
        raw = np.array(store.states, dtype=np.float64)
        states = spec.normalize(raw)
        actions = np.array(store.actions, dtype=np.int64)
        self._states = states
        self._deltas = spec.to_body(spec.difference(store.next_states, raw), states)
        self._actions_of = actions
        self.unit = self._units(states, scale)
        #: the recorded range of each attribute (diagnostics; predictions are not clipped)
        self.recorded_low: FloatArray = states.min(axis=0) if len(states) else np.zeros(
            self.dim)
        self.recorded_high: FloatArray = states.max(axis=0) if len(states) else np.zeros(
            self.dim)
        self._columns = self._feature_columns()
        self.feature_dim = len(self._columns)
        self._features = self.features(states)
        #: index of the pseudo-action "whatever the recorded behaviour did here" (its fit uses
        #: the nearest transitions of any action: between nudges the nominal policy acts)
        self.behaviour = self.n_actions
        self.counts: IntArray = np.bincount(actions, minlength=self.n_actions).astype(np.int64)
        self.mean_delta: FloatArray = np.zeros((self.n_actions + 1, self.dim))
        for a in range(self.n_actions):
            if self.counts[a]:
                self.mean_delta[a] = self._deltas[actions == a].mean(axis=0)
        if len(states):
            self.mean_delta[self.behaviour] = self._deltas.mean(axis=0)
        spread = self._deltas.std(axis=0) if len(states) > 1 else np.ones(self.dim)
        self._delta_floor = np.maximum(1e-3 * spread, 1e-12)
        self._tree: Any = (cKDTree(self._embed(self._features, actions))
                           if len(states) and self.feature_dim else None)
        self._any_tree: Any = None
        self._bound = min(self.radius, _ACTION_GAP / 2)

    @classmethod
    def for_model(cls, model: Any, store: TransitionStore | None = None,
                  **options: Any) -> LearnedDynamics:
        """The dynamics of a model's spec over its store (or ``store``).

        ``options`` are the constructor's; a declared spec's ``neighbors``, ``radius`` and
        ``min_support`` replace ``k``, ``radius`` and ``min_support``.
        """
        spec = DynamicsSpec.of_model(model)
        if spec.declared:
            for key, name in (('k', 'neighbors'), ('radius', 'radius'),
                              ('min_support', 'min_support')):
                if getattr(spec, name) is not None:
                    options[key] = getattr(spec, name)
            if options.get('min_support', 8) > options.get('k', 32):
                options['k'] = options['min_support']
        return cls(store if store is not None else model.transitions, spec, **options)

    @property
    def scale(self) -> FloatArray:
        """The feature unit of each attribute (a difference of this much counts as 1)."""
        return self.unit

    # --- the feature space -------------------------------------------------------------

    def _units(self, states: FloatArray, scale: Sequence[float] | None) -> FloatArray:
        spec = self.spec
        if scale is not None:
            given = np.asarray(scale, dtype=np.float64)
            if given.shape != (self.dim,) or not np.all(np.isfinite(given)) or np.any(
                    given <= 0):
                raise ConfigError(f'dynamics scale must be {self.dim} positive values, got '
                                  f'{list(scale)}')
        unit = np.ones(self.dim)
        for j, name in enumerate(spec.state_names):
            declared = spec.unit(name)
            if declared is not None:
                unit[j] = declared
            elif spec.angle_mask[j]:
                unit[j] = 1.0
            elif scale is not None:
                unit[j] = float(np.asarray(scale, dtype=np.float64)[j])
            elif len(states) > 1:
                sd = float(states[:, j].std())
                unit[j] = sd if sd > 1e-9 else 1.0
        return unit

    def _feature_columns(self) -> list[tuple[int, str]]:
        """(attribute, kind) per feature column: ``lin``, or ``cos``/``sin`` for an angle."""
        cols: list[tuple[int, str]] = []
        mask, angles = self.spec.depends_mask, self.spec.angle_mask
        for j in range(self.dim):
            if not mask[j]:
                continue
            cols += [(j, 'cos'), (j, 'sin')] if angles[j] else [(j, 'lin')]
        return cols

    def features(self, states: FloatArray) -> FloatArray:
        """Return the features of states (n, feature_dim)."""
        s = np.asarray(states, dtype=np.float64)
        out = np.empty(s.shape[:-1] + (len(self._columns),))
        for c, (j, kind) in enumerate(self._columns):
            v = s[..., j]
            out[..., c] = (np.cos(v) if kind == 'cos' else np.sin(v) if kind == 'sin'
                           else v) / self.unit[j]
        return out

    def _feature_jacobian(self, states: FloatArray) -> FloatArray:
        """d(features) / d(state) at each row: (n, dim, feature_dim)."""
        out = np.zeros((len(states), self.dim, len(self._columns)))
        for c, (j, kind) in enumerate(self._columns):
            v = states[:, j]
            out[:, j, c] = (-np.sin(v) if kind == 'cos' else np.cos(v) if kind == 'sin'
                            else 1.0) / self.unit[j]
        return out

    def _embed(self, features: FloatArray, actions: IntArray) -> FloatArray:
        out: FloatArray = np.concatenate(
            [features, _ACTION_GAP * actions[:, None].astype(np.float64)], axis=1)
        return out

    # --- neighbours and fits -----------------------------------------------------------

    def _neighbors(self, phi: FloatArray, actions: IntArray) -> IntArray:
        """Indices (n, k) of each row's nearest transitions of its action; -1 for none."""
        n = len(phi)
        out = np.full((n, self.k), -1, dtype=np.int64)
        if self._tree is None or n == 0:
            return out
        k = min(self.k, self.size)
        mine = actions < self.behaviour
        for rows in (mine, ~mine):
            if not np.any(rows):
                continue
            if rows is mine:
                tree, query = self._tree, self._embed(phi[rows], actions[rows])
            else:
                if self._any_tree is None:
                    self._any_tree = cKDTree(self._features)
                tree, query = self._any_tree, phi[rows]
            dist, idx = tree.query(query, k=k, eps=self.eps, distance_upper_bound=self._bound)
            idx = np.asarray(idx, dtype=np.int64).reshape(-1, k)
            idx[~np.isfinite(np.asarray(dist).reshape(-1, k))] = -1
            out[rows, :k] = idx
        return out

    def _fit(self, phi: FloatArray, actions: IntArray,
             idx: IntArray) -> tuple[FloatArray, FloatArray, IntArray]:
        """Body-frame offsets (n, dim), feature slopes (n, f, dim) and support of each row."""
        n, d, f = len(phi), self.dim, self.feature_dim
        valid = idx >= 0
        support = valid.sum(axis=1).astype(np.int64)
        offset = self.mean_delta[actions].copy()
        slopes = np.zeros((n, f, d))
        if f == 0:  # depends on nothing: the action's mean change, known where recorded
            counts = np.append(self.counts, self.size)[actions]
            return offset, slopes, counts.astype(np.int64)
        ok = support >= self.min_support
        if not np.any(ok):
            return offset, slopes, support
        safe_idx = np.where(valid, idx, 0)[ok]
        raw = self._deltas[safe_idx]                           # (m, k, d)
        if self.trim > 0:
            keep = valid[ok] & self._inliers(raw, valid[ok])
            trimmed = keep.sum(axis=1)
            enough = trimmed >= self.min_support
            rows = np.flatnonzero(ok)
            ok[rows[~enough]] = False
            support[rows] = trimmed
            safe_idx, raw, keep = safe_idx[enough], raw[enough], keep[enough]
            if not np.any(ok):
                return offset, slopes, support
            w = keep.astype(np.float64)
        else:
            w = valid[ok].astype(np.float64)                   # (m, k)
        y = raw * w[..., None]
        count = w.sum(axis=1)
        if self.fit_kind == 'mean':
            offset[ok] = y.sum(axis=1) / count[:, None]
            return offset, slopes, support
        z = (self._features[safe_idx] - phi[ok][:, None, :]) * w[..., None]   # (m, k, f)
        design = np.concatenate([w[..., None], z], axis=2)
        gram = np.einsum('mki,mkj->mij', design, design)
        reg = np.full(f + 1, self.ridge)
        reg[0] = 1e-9
        gram += reg * count[:, None, None] * np.eye(f + 1)
        rhs = np.einsum('mki,mkj->mij', design, y)
        coef = np.linalg.solve(gram, rhs)                      # (m, f+1, d)
        offset[ok] = coef[:, 0, :]
        slopes[ok] = coef[:, 1:, :]
        return offset, slopes, support

    def _inliers(self, raw: FloatArray, valid: BoolArray) -> BoolArray:
        """Neighbours whose change is within ``trim`` robust deviations of their median."""
        masked = np.where(valid[..., None], raw, np.nan)
        med = np.nanmedian(masked, axis=1, keepdims=True)
        dev = np.abs(raw - med)
        mad = np.nanmedian(np.where(valid[..., None], dev, np.nan), axis=1, keepdims=True)
        bound = self.trim * np.maximum(1.4826 * mad, self._delta_floor)
        inside: BoolArray = np.all(dev <= bound, axis=2)
        return inside

    def _known(self, support: IntArray) -> BoolArray:
        out: BoolArray = support >= self.min_support
        return out

    # --- queries -----------------------------------------------------------------------

    def query(self, states: Any, actions: Any) -> DynamicsQuery:
        """Predict each (state row, action) pair, with its support (see the module doc)."""
        s = self.spec.normalize(as_states(states, self.dim))
        a = self._actions(actions, len(s))
        nxt = np.empty_like(s)
        support = np.zeros(len(s), dtype=np.int64)
        distance = np.full(len(s), np.inf)
        for start in range(0, len(s), _CHUNK):
            sl = slice(start, start + _CHUNK)
            phi = self.features(s[sl])
            idx = self._neighbors(phi, a[sl])
            offset, _, sup = self._fit(phi, a[sl], idx)
            nxt[sl] = s[sl] + self.spec.to_world(offset, s[sl])
            support[sl] = sup
            if self.feature_dim == 0:
                distance[sl] = np.where(sup > 0, 0.0, np.inf)
            elif self._tree is not None:
                first = idx[:, 0]
                near = first >= 0
                d = np.full(len(first), np.inf)
                d[near] = np.linalg.norm(self._features[first[near]] - phi[near], axis=1)
                distance[sl] = d
        return DynamicsQuery(self.spec.normalize(nxt), self._known(support), support, distance)

    def predict(self, states: Any, actions: Any) -> FloatArray:
        """Return the predicted next states (an unknown row: the action's mean change)."""
        return self.query(states, actions).next_states

    def known(self, states: Any, actions: Any) -> BoolArray:
        """Return whether each (state, action) row has ``min_support`` transitions nearby."""
        return self.query(states, actions).known

    def support(self, states: Any, actions: Any) -> IntArray:
        """Return how many recorded transitions lie behind each row's prediction."""
        return self.query(states, actions).support

    def _actions(self, actions: Any, n: int) -> IntArray:
        return as_action_rows(actions, n, self.behaviour + 1, extra='the recorded behaviour')

    # --- linearisations (the planner) --------------------------------------------------

    def _linearized(self, states: FloatArray, actions: IntArray
                    ) -> tuple[FloatArray, FloatArray, IntArray]:
        """World-frame change (n, dim), its Jacobian (n, dim, dim) and support per row."""
        phi = self.features(states)
        offset, slopes, support = self._fit(phi, actions, self._neighbors(phi, actions))
        body_jac = np.einsum('ndf,nfe->nde', self._feature_jacobian(states), slopes)
        spec = self.spec
        change = spec.to_world(offset, states)
        jac = spec.to_world(body_jac, states[:, None, :])
        cols = spec.frame_columns()
        if cols is not None:  # the rotation's own dependence on the heading
            x, y, h = cols
            c, s = np.cos(states[:, h]), np.sin(states[:, h])
            jac[:, h, x] += -s * offset[:, x] - c * offset[:, y]
            jac[:, h, y] += c * offset[:, x] - s * offset[:, y]
        return change, jac, support

    def around(self, state: Any, *, behaviour: bool = False) -> LocalFit:
        """Fit every action's effect once around ``state`` (and the behaviour's, if asked)."""
        s = self.spec.normalize(as_state(state, self.dim))
        n = self.n_actions + (1 if behaviour else 0)
        centers = np.broadcast_to(s, (n, self.dim)).copy()
        change, jac, support = self._linearized(centers, np.arange(n, dtype=np.int64))
        return LocalFit(s.copy(), change, jac, support, self._known(support))

    def gains_around(self, states: FloatArray, *, behaviour: bool = False
                     ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Fit every action around each row of ``states`` (shape (m, dim)).

        Returns ``(gain, bias, local)`` of shapes (m, n, dim, dim), (m, n, dim), (m, n) with
        ``n = n_actions (+ 1 for the behaviour)``: row i's prediction under action a is
        ``s @ gain[i, a] + bias[i, a]`` (as :class:`LocalFit`).
        """
        m, d = len(states), self.dim
        n = self.n_actions + (1 if behaviour else 0)
        centers = np.repeat(self.spec.normalize(states), n, axis=0)
        acts = np.tile(np.arange(n, dtype=np.int64), m)
        change, jac, support = self._linearized(centers, acts)
        jac = jac.reshape(m, n, d, d)
        gain: FloatArray = np.eye(d)[None, None] + jac
        bias: FloatArray = change.reshape(m, n, d) - np.einsum(
            'mnd,mnde->mne', centers.reshape(m, n, d), jac)
        return gain, bias, self._known(support).reshape(m, n)

    # --- where data is missing ---------------------------------------------------------

    def missing_region(self, state: FloatArray, action: int) -> str:
        """A coarse label of where data for ``action`` is missing at ``state``.

        The depends-on attribute farthest outside the action's recorded range (``w above the
        recorded range``), else ``sparse inside the recorded ranges``.
        """
        mine = self._states[self._actions_of == action] if action < self.n_actions else \
            self._states
        if len(mine) < self.min_support:
            return 'action barely recorded'
        worst, label = 0.0, 'sparse inside the recorded ranges'
        for j in np.flatnonzero(self.spec.depends_mask & ~self.spec.angle_mask):
            low, high = float(mine[:, j].min()), float(mine[:, j].max())
            off = max(low - state[j], state[j] - high, 0.0) / self.unit[j]
            if off > worst:
                side = 'below' if state[j] < low else 'above'
                worst = off
                label = f'{self.spec.state_names[j]} {side} the recorded range'
        return label

    def describe_missing(self, state: FloatArray, action: int,
                         action_names: Sequence[str] = ()) -> str:
        """Say why (state, action) is unknown: the depends-on values and the recorded ranges."""
        name = action_names[action] if action < len(action_names) else (
            'the recorded behaviour' if action == self.behaviour else str(action))
        count = self.counts[action] if action < self.n_actions else self.size
        if count < self.min_support:
            return f'{name!r} has {count} recorded transitions'
        mine = self._states[self._actions_of == action] if action < self.n_actions else \
            self._states
        parts = []
        for j in np.flatnonzero(self.spec.depends_mask):
            attr = self.spec.state_names[j]
            if self.spec.angle_mask[j]:
                parts.append(f'{attr}={state[j]:+.2f}')
                continue
            low, high = float(mine[:, j].min()), float(mine[:, j].max())
            mark = '' if low <= state[j] <= high else f' (recorded {low:+.2f}..{high:+.2f})'
            parts.append(f'{attr}={state[j]:+.2f}{mark}')
        radius = f'{self.radius:g}' if math.isfinite(self.radius) else 'inf'
        return (f'fewer than {self.min_support} transitions of {name!r} within {radius} of '
                f'{", ".join(parts) or "any state"}')


def _check_options(k: int, radius: float, min_support: int, ridge: float, fit: str,
                   eps: float, trim: float) -> None:
    if k < 1:
        raise ConfigError(f'learned dynamics k must be >= 1, got {k}')
    if not radius > 0:
        raise ConfigError(f'learned dynamics radius must be > 0, got {radius}')
    if not 1 <= min_support <= k:
        raise ConfigError(f'min_support must be in 1..k={k}, got {min_support}')
    if not (ridge >= 0 and math.isfinite(ridge)):
        raise ConfigError(f'ridge must be finite and >= 0, got {ridge}')
    if not (eps >= 0 and math.isfinite(eps)):
        raise ConfigError(f'learned dynamics eps must be finite and >= 0, got {eps}')
    if not (trim >= 0 and math.isfinite(trim)):
        raise ConfigError(f'learned dynamics trim must be finite and >= 0, got {trim}')
    if fit not in FITS:
        raise ConfigError(f'learned dynamics fit must be one of {list(FITS)}, got {fit!r}')
