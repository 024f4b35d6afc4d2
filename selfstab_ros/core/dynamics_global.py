"""The global learned dynamics: one ridge fit per action over the whole record.

The sibling of :class:`~selfstab_ros.core.dynamics.LearnedDynamics` behind the same
:class:`~selfstab_ros.core.dynamics.Dynamics` protocol and the same
:class:`~selfstab_ros.core.dynamics.DynamicsSpec`: the change of the state under an action is
``phi(s) @ W[a]``, where ``phi`` is a constant and the spec's ``depends_on`` attributes (an
angle as its cos and sin), fitted by ridge regression on every recorded transition of the
action at once (a second fit drops gross outliers: pushes left in a log, touchdowns). Where
the effect really is linear in those features (a lander in flight: an engine's impulse is a
body-frame vector rotated by the tilt, and position integrates the velocity), one fit serves
the whole state space, and a prediction is one matrix product whatever the number of rows:
what a planner rolling out 150 steps of dozens of candidates per decision needs. The local
k-NN fit stays the one for effects that change from place to place.

What the model knows:

* ``serves``: (attribute, low, high) bounds outside which the fit does not apply at all, a
  per-model rule in parameter terms (a lander's legs on the ground: contact is not linear in
  these features); a transition is fitted only when both its ends are served;
* a support box per action over the recorded features, widened by ``margin`` of each
  feature's spread: ``known`` is False outside it. Nothing is clipped into the record.

Position is not a feature unless the spec says so, so a record flown inside Z informs
predictions outside it. Nothing is stored in the model file: fitting 20 000 transitions
takes a few milliseconds, so the model is refitted whenever it is built.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import DynamicsSpec
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.core.validation import as_action_rows, as_states

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: A fit needs at least this many transitions per feature.
SAMPLES_PER_FEATURE = 4


@dataclass(frozen=True)
class Bound:
    """The range of one attribute where the fit applies (inclusive)."""

    attribute: str
    low: float
    high: float


def parse_bound(text: Any) -> tuple[str, float, float]:
    """Return ``(attribute, low, high)`` of an ``attribute:low:high`` entry (inf allowed).

    Raises:
        ConfigError: for an entry of another shape, a non-number or low > high.

    """
    parts = text.split(':') if isinstance(text, str) else []
    try:
        if len(parts) != 3 or not parts[0].strip():
            raise ValueError
        low, high = float(parts[1]), float(parts[2])
    except ValueError:
        raise ConfigError(f'bound {text!r} is not attribute:low:high (e.g. '
                          "'leg1:-inf:0.5')") from None
    if not low <= high:
        raise ConfigError(f'bound {text!r} needs low <= high')
    return parts[0].strip(), low, high


class GlobalDynamics:
    """``s' = s + phi(s) @ W[a]``, one ridge fit per action on every recorded transition.

    Args:
        store: the recorded transitions.
        spec: the feature space (default: every attribute, none an angle).
        serves: the bounds where the fit applies (see the module docstring).
        ridge: L2 penalty on the weights, per transition (the constant's is tiny too).
        margin: widening of the support box, in units of each feature's recorded spread.
        outlier: the second fit keeps transitions within this many robust deviations
            (1.4826 MAD) of the first fit in every attribute.

    Attributes:
        samples: transitions behind each action's fit (0: the action is unknown).
        residual_scale: (n_actions, dim) the robust one-step residual of each fit, the unit
            in which a transition is judged against the model (e.g. by the fault detector).
        changing: per attribute, whether any fitted transition changed it.

    """

    def __init__(self, store: TransitionStore, spec: DynamicsSpec | None = None, *,
                 serves: Sequence[Bound] = (), ridge: float = 1e-6, margin: float = 0.1,
                 outlier: float = 6.0) -> None:
        """Fit every action on the store's transitions."""
        spec = spec or DynamicsSpec.everything(tuple(f'x{i}' for i in range(store.dim)))
        if spec.dim != store.dim:
            raise ConfigError(f'the dynamics spec has {spec.dim} attributes, the transitions '
                              f'{store.dim}')
        for name, value in (('ridge', ridge), ('margin', margin), ('outlier', outlier)):
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f'global dynamics {name} must be finite and >= 0, got '
                                  f'{value}')
        names = list(spec.state_names)
        self.spec = spec
        self.dim, self.n_actions = store.dim, store.n_actions
        self.ridge, self.margin, self.outlier = float(ridge), float(margin), float(outlier)
        serve = []
        for b in serves:
            if b.attribute not in names:
                raise ConfigError(f'served bound {b.attribute!r} is not a state attribute '
                                  f'(one of {names})')
            serve.append((names.index(b.attribute), float(b.low), float(b.high)))
        self.serves = tuple(serve)
        self._lin = np.asarray([j for j in range(self.dim) if spec.depends_mask[j]
                                and not spec.angle_mask[j]], dtype=np.int64)
        self._ang = np.asarray([j for j in range(self.dim) if spec.depends_mask[j]
                                and spec.angle_mask[j]], dtype=np.int64)
        self.feature_dim = 1 + len(self._lin) + 2 * len(self._ang)
        nl, na = len(self._lin), len(self._ang)
        self._lin_cols = tuple((1 + i, int(j)) for i, j in enumerate(self._lin))
        self._ang_cols = tuple((1 + nl + i, 1 + nl + na + i, int(j))
                               for i, j in enumerate(self._ang))
        self.body_frame = bool(spec.body_frame)
        self.weights: FloatArray = np.zeros((self.feature_dim, self.n_actions * self.dim))
        self.low: FloatArray = np.full((self.n_actions, self.feature_dim), np.inf)
        self.high: FloatArray = np.full((self.n_actions, self.feature_dim), -np.inf)
        self.samples: IntArray = np.zeros(self.n_actions, dtype=np.int64)
        self.residual_scale: FloatArray = np.ones((self.n_actions, self.dim))
        self.changing: BoolArray = np.zeros(self.dim, dtype=np.bool_)
        self._fit(store)

    @classmethod
    def for_model(cls, model: Any, store: TransitionStore | None = None,
                  spec: DynamicsSpec | None = None, **options: Any) -> GlobalDynamics:
        """The global fit of a model's store (or ``store``) in its spec's feature space."""
        return cls(store if store is not None else model.transitions,
                   spec or DynamicsSpec.of_model(model), **options)

    # --- the feature space -------------------------------------------------------------

    def features(self, states: FloatArray) -> FloatArray:
        """Return ``phi`` of state rows (n, dim): (n, feature_dim)."""
        out = np.ones((len(states), self.feature_dim))
        self.features_into(states, out)
        return out

    def features_into(self, states: FloatArray, out: FloatArray) -> None:
        """Write ``phi`` of state rows into ``out`` (n, feature_dim): the rollouts' hot path.

        Column 0 (the constant) is left as it is: ``out`` is allocated with ones. One column
        at a time: on the few attributes of a state, cheaper than fancy indexing.
        """
        for col, j in self._lin_cols:
            out[:, col] = states[:, j]
        for cos_col, sin_col, j in self._ang_cols:
            np.cos(states[:, j], out=out[:, cos_col])
            np.sin(states[:, j], out=out[:, sin_col])

    def served(self, states: FloatArray) -> BoolArray:
        """Return the rows inside every ``serves`` bound."""
        ok = np.ones(len(states), dtype=np.bool_)
        for j, low, high in self.serves:
            ok &= (states[:, j] >= low) & (states[:, j] <= high)
        return ok

    # --- the fit -----------------------------------------------------------------------

    def _fit(self, store: TransitionStore) -> None:
        spec = self.spec
        s = spec.normalize(np.asarray(store.states, dtype=np.float64))
        s2 = np.asarray(store.next_states, dtype=np.float64)
        a = np.asarray(store.actions, dtype=np.int64)
        delta = spec.to_body(spec.difference(s2, s), s)
        keep = self.served(s) & self.served(s2) & np.all(np.isfinite(delta), axis=1)
        phi = self.features(s)
        d, f = self.dim, self.feature_dim
        enough = SAMPLES_PER_FEATURE * f
        for act in range(self.n_actions):
            rows = keep & (a == act)
            if int(rows.sum()) < enough:
                continue
            p, y = phi[rows], delta[rows]
            w = self._solve(p, y)
            res = y - p @ w
            if self.outlier > 0:
                med = np.median(res, axis=0)
                mad = 1.4826 * np.median(np.abs(res - med), axis=0)
                inlier = np.all(np.abs(res - med) <= self.outlier * mad + 1e-12, axis=1)
                if int(inlier.sum()) >= enough:
                    p, y = p[inlier], y[inlier]
                    w = self._solve(p, y)
                    res = y - p @ w
            self.weights[:, act * d:(act + 1) * d] = w
            self.samples[act] = len(p)
            self.residual_scale[act] = 1.4826 * np.median(np.abs(res), axis=0) + 1e-9
            self.changing |= np.any(np.abs(y) > 1e-12, axis=0)
            spread = p.max(axis=0) - p.min(axis=0)
            self.low[act] = p.min(axis=0) - self.margin * spread
            self.high[act] = p.max(axis=0) + self.margin * spread

    def _solve(self, p: FloatArray, y: FloatArray) -> FloatArray:
        gram = p.T @ p
        gram[np.diag_indices_from(gram)] += self.ridge * len(p)
        return np.asarray(np.linalg.solve(gram, p.T @ y), dtype=np.float64)

    # --- queries -----------------------------------------------------------------------

    def deltas_all(self, states: FloatArray) -> FloatArray:
        """Return every action's predicted change at each row: (n, n_actions, dim)."""
        s = np.asarray(states, dtype=np.float64)
        out: FloatArray = (self.features(s) @ self.weights).reshape(len(s), self.n_actions,
                                                                    self.dim)
        if self.body_frame:
            out = self.spec.to_world(out, s[:, None, :])
        return out

    def predict(self, states: Any, actions: Any) -> FloatArray:
        """Return the predicted next states (angles wrapped; unknown rows are not trusted)."""
        s = self.spec.normalize(as_states(states, self.dim))
        a = self._actions(actions, len(s))
        change = self.deltas_all(s)[np.arange(len(s)), a]
        return self.spec.normalize(s + change)

    def known(self, states: Any, actions: Any) -> BoolArray:
        """Return the rows served, inside their action's support box, of a fitted action."""
        s = self.spec.normalize(as_states(states, self.dim))
        a = self._actions(actions, len(s))
        phi = self.features(s)
        ok: BoolArray = np.all((phi >= self.low[a]) & (phi <= self.high[a]), axis=1)
        return ok & (self.samples[a] > 0) & self.served(s)

    def missing(self, state: Any, action: int, action_names: Sequence[str] = ()
                ) -> tuple[str, str]:
        """Say why (state, action) is unknown: (a coarse region, a sentence).

        Outside a ``serves`` bound, a never-fitted action, or the feature farthest outside
        the action's support box (an angle's cos or sin names the angle).
        """
        s = self.spec.normalize(as_states(np.atleast_2d(np.asarray(state, dtype=np.float64)),
                                          self.dim))[0]
        names = self.spec.state_names
        name = action_names[action] if 0 <= action < len(action_names) else str(action)
        for j, low, high in self.serves:
            if not low <= s[j] <= high:
                return (f'{names[j]} outside where the model applies',
                        f'{names[j]}={s[j]:+.2f} is outside the served bound '
                        f'{low:g}..{high:g}: the global model does not apply there')
        if not 0 <= action < self.n_actions or self.samples[action] == 0:
            return ('action barely recorded',
                    f'{name!r} has too few recorded transitions for a fit')
        phi = self.features(s[None])[0]
        box_low, box_high = self.low[action], self.high[action]
        off = np.maximum(box_low - phi, phi - box_high) / np.maximum(box_high - box_low, 1e-12)
        col = int(np.argmax(off))
        attribute = {c: j for c, j in self._lin_cols}
        for cos_col, sin_col, j in self._ang_cols:
            attribute[cos_col] = attribute[sin_col] = j
        at = attribute.get(col)
        if at is None or off[col] <= 0:
            return ('sparse inside the recorded ranges', f'{name!r} is unknown here')
        side = 'below' if phi[col] < box_low[col] else 'above'
        if self.spec.angle_mask[at]:
            return (f'{names[at]} outside the recorded range',
                    f'{names[at]}={s[at]:+.2f} is outside the angles {name!r} was recorded '
                    'at')
        return (f'{names[at]} {side} the recorded range',
                f'{names[at]}={s[at]:+.2f} is {side} the range {name!r} was recorded in '
                f'({box_low[col]:+.2f}..{box_high[col]:+.2f} with the margin)')

    def support(self, states: Any, actions: Any) -> IntArray:
        """Return the transitions behind each known row's fit (0 for an unknown row)."""
        a = self._actions(actions, len(as_states(states, self.dim)))
        out: IntArray = np.where(self.known(states, actions), self.samples[a], 0)
        return out

    def residuals(self, states: Any, actions: Any, next_states: Any) -> FloatArray:
        """Return the observed minus the predicted change, in each action's residual scale."""
        s = self.spec.normalize(as_states(states, self.dim))
        a = self._actions(actions, len(s))
        err = self.spec.difference(as_states(next_states, self.dim), self.predict(s, a))
        out: FloatArray = err / self.residual_scale[a]
        return out

    def _actions(self, actions: Any, n: int) -> IntArray:
        return as_action_rows(actions, n, self.n_actions)
