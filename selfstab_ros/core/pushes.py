"""Pushes: a change of the state no action explains, judged against the recorded transitions.

One test serves two places. The stabilizer asks it mid-recovery (a push re-aims eta), and the
model's learning step asks it of every transition it is given (:class:`LearningPushTest`), so
a push recorded in a log, or met while the node learns online, is left out of Omega and the
transition store instead of being learned as an action's effect. Both compare a change with
the recorded changes (:func:`change_spread`): a push deviates from an action's mean change by
more than ``jump_factor`` RMS deviations *and* by more than twice the 99.9% quantile of that
action's recorded deviations, in some attribute. Angle attributes (the model spec's
``dynamics.angles``) are compared wrapped, so a turn across +-pi is no push.

The learning step judges against what the store kept so far, and a push it let in would widen
the limits it is judged by, so it is stricter about what counts as explained and never
narrower than the robot's own steps: a change is a push only when *no* action with enough
recorded transitions explains it, the limits are never below twice Sigma's representative
step (``changes.sign.step``: "what an action moves the robot in one control step"), and with
a declared body frame the changes are compared in the robot's frame (a forward move is the
same at every heading). Before any action has enough transitions, a change of more than
:data:`GROSS_STEPS` representative steps in some attribute is a push.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import DynamicsSpec, wrap
from selfstab_ros.core.transitions import TransitionStore

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]

#: Recorded transitions of an action needed before its changes' spread flags pushes.
MIN_SPREAD_EVIDENCE = 10
#: A push deviates by more than USUAL_MARGIN times this quantile of the recorded deviations.
USUAL_QUANTILE = 0.999
USUAL_MARGIN = 2.0
#: The learning step's jump factor (the stabilizer's default ``jump_factor``).
LEARNING_JUMP_FACTOR = 8.0
#: Before any action is judged: a change of more than this many representative steps.
GROSS_STEPS = 4.0


def change_spread(store: TransitionStore, n_actions: int, dim: int, jump_factor: float,
                  angles: BoolArray | None = None
                  ) -> tuple[list[list[float]], list[list[float]]]:
    """Per action and attribute: the mean recorded change and the push limit.

    An action's change of attribute i counts as a push when it deviates from the action's
    mean change of i by more than ``jump_factor`` RMS deviations *and* by more than twice what
    99.9% of its recorded transitions did (so rare but normal jumps seen in training, like a
    lander's leg touching down, are no push, and one extreme recorded outlier does not blind
    the test). Actions with fewer than :data:`MIN_SPREAD_EVIDENCE` recorded transitions get no
    limit (inf). ``angles``: attributes whose changes are wrapped to [-pi, pi) first.
    """
    deltas = store.deltas
    if angles is not None and np.any(angles):
        deltas[:, angles] = wrap(deltas[:, angles])
    return spread_of(deltas, store.actions, n_actions, jump_factor)


def spread_of(deltas: FloatArray, actions: NDArray[np.int64], n_actions: int,
              jump_factor: float) -> tuple[list[list[float]], list[list[float]]]:
    """:func:`change_spread` of given changes (n, dim) and their actions."""
    dim = deltas.shape[1]
    means = np.zeros((n_actions, dim))
    limits = np.full((n_actions, dim), np.inf)
    for a in range(n_actions):
        mine = deltas[actions == a]
        if len(mine) < MIN_SPREAD_EVIDENCE:
            continue
        means[a] = mine.mean(axis=0)
        residual = np.abs(mine - means[a])
        rms = np.sqrt(np.mean(residual * residual, axis=0))
        usual = np.quantile(residual, USUAL_QUANTILE, axis=0)
        limits[a] = np.maximum(jump_factor * rms, USUAL_MARGIN * usual)
        limits[a] += 1e-9 * (1.0 + np.abs(means[a]))
    return means.tolist(), limits.tolist()


def beyond(delta: list[float], mean: list[float], limit: list[float]) -> bool:
    """Whether some attribute's change deviates from ``mean`` by more than its ``limit``."""
    for d, m, lim in zip(delta, mean, limit):
        if abs(d - m) > lim:
            return True
    return False


class SpreadCache:
    """A store's spread (means, limits), refreshed when it changed by an eighth (>= 64)."""

    __slots__ = ('n_actions', 'dim', 'jump_factor', 'angles', '_cached')

    def __init__(self, n_actions: int, dim: int, jump_factor: float,
                 angles: BoolArray | None = None) -> None:
        """Cache :func:`change_spread` of stores of ``n_actions`` actions."""
        self.n_actions, self.dim, self.jump_factor = n_actions, dim, jump_factor
        self.angles = angles if angles is not None and np.any(angles) else None
        self._cached: tuple[int, list[list[float]], list[list[float]]] | None = None

    def compute(self, store: TransitionStore) -> tuple[list[list[float]], list[list[float]]]:
        """The spread of the store now (uncached)."""
        return change_spread(store, self.n_actions, self.dim, self.jump_factor, self.angles)

    def get(self, store: TransitionStore) -> tuple[list[list[float]], list[list[float]]]:
        """Return (means, limits) of ``store``, recomputed when it changed enough."""
        cached = self._cached
        if cached is None or store.version - cached[0] > max(64, len(store) // 8) \
                or store.version < cached[0]:
            means, limits = self.compute(store)
            self._cached = cached = (store.version, means, limits)
        return cached[1], cached[2]


class _LearningSpread(SpreadCache):
    """The learning step's spread: changes in the dynamics' frame, limits floored."""

    __slots__ = ('spec', 'floor')

    def __init__(self, n_actions: int, spec: DynamicsSpec, floor: FloatArray,
                 jump_factor: float) -> None:
        super().__init__(n_actions, spec.dim, jump_factor, spec.angle_mask)
        self.spec, self.floor = spec, floor

    def compute(self, store: TransitionStore) -> tuple[list[list[float]], list[list[float]]]:
        deltas = self.spec.to_body(self.spec.difference(store.next_states, store.states),
                                   self.spec.normalize(store.states))
        means, limits = spread_of(deltas, store.actions, self.n_actions, self.jump_factor)
        floor = self.floor.tolist()
        return means, [[max(v, f) for v, f in zip(row, floor)] for row in limits]


class LearningPushTest:
    """Whether a transition offered to the model for learning is a push (module docstring).

    Args:
        n_actions: the model's actions.
        spec: the model's dynamics spec (angles, body frame).
        step: Sigma's representative step per attribute, or None (no floor, no gross rule).
        jump_factor: of :func:`change_spread`.

    """

    __slots__ = ('_spread', 'n_actions', 'spec', '_gross')

    def __init__(self, n_actions: int, spec: DynamicsSpec, step: FloatArray | None,
                 jump_factor: float = LEARNING_JUMP_FACTOR) -> None:
        """Judge transitions of ``n_actions`` actions."""
        self.n_actions, self.spec = n_actions, spec
        floor = np.zeros(spec.dim) if step is None else USUAL_MARGIN * np.asarray(step)
        self._gross = None if step is None else (GROSS_STEPS * np.asarray(step)).tolist()
        self._spread = _LearningSpread(n_actions, spec, floor, jump_factor)

    def is_push(self, state: FloatArray, delta: FloatArray, store: TransitionStore) -> bool:
        """Whether ``delta`` (wrapped where angles are) from ``state`` is a push."""
        d = self.spec.to_body(delta, state).tolist() if self.spec.body_frame else delta.tolist()
        means, limits = self._spread.get(store)
        judged = [b for b in range(self.n_actions) if limits[b][0] != np.inf]
        if not judged:
            gross = self._gross
            return gross is not None and beyond(d, [0.0] * len(d), gross)
        return all(beyond(d, means[b], limits[b]) for b in judged)
