"""``greedy``: the paper's Algorithm 1 literally (lines 5-6), for reproduction."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.strategies.base import Nudge
from selfstab_ros.core.strategies.geometry import greedy_sigma

FloatArray = NDArray[np.float64]


class GreedyStrategy:
    """The paper's Algorithm 1 (lines 5-6), for reproduction."""

    name = 'greedy'

    def __init__(self, model: SafetyModel) -> None:
        """Bind to the model's Omega and Sigma."""
        self.model = model

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Nothing to prepare: the paper's method keeps no state."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the paper's nudge: best sigma toward eta, then its most likely action."""
        sigma = greedy_sigma(self.model, state, target, self.model.omega.achievable())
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

