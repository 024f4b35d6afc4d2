"""``lookahead``: one-step prediction with Omega's mean change per action."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.strategies.base import Nudge
from selfstab_ros.core.strategies.geometry import nudge_for

FloatArray = NDArray[np.float64]


class LookaheadStrategy:
    """One-step look-ahead with Omega's mean change per action (continuous, coupled states)."""

    name = 'lookahead'

    def __init__(self, model: SafetyModel) -> None:
        """Bind to the model's Omega."""
        self.model = model

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Nothing to prepare."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the action whose expected next state is nearest to eta."""
        actions, means = self.model.omega.mean_changes()
        if len(actions) == 0:
            return None
        distances = self.model.metric.norm(state + means - target)
        return nudge_for(self.model, int(actions[int(distances.argmin())]), state, target)

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """The look-ahead uses Omega as learned; it does not adapt within a recovery."""

    def refresh(self) -> None:
        """Nothing is cached: Omega is read at every choice."""
