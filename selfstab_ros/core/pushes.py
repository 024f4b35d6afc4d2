"""Pushes: a change of the state no action explains, judged against the recorded transitions.

One test serves two places. The stabilizer asks it mid-recovery (a push re-aims eta), and the
model's learning step asks it of every transition it is given (:class:`LearningPushTest`), so
a push recorded in a log, or met while the node learns online, is left out of Omega and the
transition store instead of being learned as an action's effect. Both compare a change with
the recorded changes of the action taken (:func:`change_spread`): a push deviates from the
action's mean change by more than ``jump_factor`` RMS deviations *and* by more than twice the
99.9% quantile of that action's recorded deviations, in some attribute. Angle attributes
(the model spec's ``dynamics.angles``) are compared wrapped, so a turn across +-pi is no push.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import wrap
from selfstab_ros.core.transitions import TransitionStore

BoolArray = NDArray[np.bool_]

#: Recorded transitions of an action needed before its changes' spread flags pushes.
MIN_SPREAD_EVIDENCE = 10
#: A push deviates by more than USUAL_MARGIN times this quantile of the recorded deviations.
USUAL_QUANTILE = 0.999
USUAL_MARGIN = 2.0
#: The learning step's jump factor (the stabilizer's default ``jump_factor``).
LEARNING_JUMP_FACTOR = 8.0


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
    deltas, actions = store.deltas, store.actions
    if angles is not None and np.any(angles):
        deltas[:, angles] = wrap(deltas[:, angles])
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
    """:func:`change_spread` of a store, refreshed when it changed by an eighth (>= 64)."""

    __slots__ = ('n_actions', 'dim', 'jump_factor', 'angles', '_cached')

    def __init__(self, n_actions: int, dim: int, jump_factor: float,
                 angles: BoolArray | None = None) -> None:
        """Cache the spread of stores of ``n_actions`` actions in ``dim`` attributes."""
        self.n_actions, self.dim, self.jump_factor = n_actions, dim, jump_factor
        self.angles = angles if angles is not None and np.any(angles) else None
        self._cached: tuple[int, list[list[float]], list[list[float]]] | None = None

    def get(self, store: TransitionStore) -> tuple[list[list[float]], list[list[float]]]:
        """Return (means, limits) of ``store``, recomputed when it changed enough."""
        cached = self._cached
        if cached is None or store.version - cached[0] > max(64, len(store) // 8) \
                or store.version < cached[0]:
            means, limits = change_spread(store, self.n_actions, self.dim, self.jump_factor,
                                          self.angles)
            self._cached = cached = (store.version, means, limits)
        return cached[1], cached[2]


class LearningPushTest:
    """Whether a transition offered to the model is a push (see the module docstring).

    The change is judged against the action's recorded changes once the store holds
    :data:`MIN_SPREAD_EVIDENCE` of them; before that, against every action that has them (a
    push is then a change none of them explains); with none, nothing is judged a push. Pushes
    are never stored, so the statistics stay those of the robot's own motion.
    """

    __slots__ = ('_spread', 'n_actions')

    def __init__(self, n_actions: int, dim: int, angles: BoolArray | None = None,
                 jump_factor: float = LEARNING_JUMP_FACTOR) -> None:
        """Judge transitions of ``n_actions`` actions in ``dim`` attributes."""
        self.n_actions = n_actions
        self._spread = SpreadCache(n_actions, dim, jump_factor, angles)

    def is_push(self, delta: list[float], action: int, store: TransitionStore) -> bool:
        """Whether ``delta`` (wrapped where angles are) under ``action`` is a push."""
        means, limits = self._spread.get(store)
        if limits[action][0] != np.inf:
            return beyond(delta, means[action], limits[action])
        judged = [b for b in range(self.n_actions) if limits[b][0] != np.inf]
        return bool(judged) and all(beyond(delta, means[b], limits[b]) for b in judged)
