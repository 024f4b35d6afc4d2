"""``lookahead``: one-step prediction with Omega's mean change per action."""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import wilson_lower_bound
from selfstab_ros.core.strategies.base import Nudge
from selfstab_ros.core.strategies.geometry import SCALAR_VALUES, _Geometry, _nudge

FloatArray = NDArray[np.float64]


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

