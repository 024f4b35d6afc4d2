"""The best state change toward eta (Algorithm 1, line 5) and the nudge Omega explains."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import wilson_lower_bound
from selfstab_ros.core.strategies.base import Nudge

FloatArray = NDArray[np.float64]


def greedy_sigma(model: SafetyModel, state: FloatArray, target: FloatArray,
                 allowed: NDArray[np.bool_]) -> int | None:
    """Return argmin_{j in Sigma, allowed} d(state + j, target) among the changes that help.

    A change helps when it brings the state strictly closer to eta. When every full step
    overshoots (continuous states, representative steps larger than what is left), the
    direction decides: the change whose infinitesimal step reduces the distance most. When
    nothing helps, None: a change that keeps the distance (e.g. of an attribute the metric does
    not weigh) is not a nudge. Ties go to the lower index.
    """
    if not allowed.any():
        return None
    metric = model.metric
    vectors = model.changes.vectors
    here = float(metric.norm(state - target))
    for scale in (1.0, 1e-6):
        gain = here - metric.norm(state + scale * vectors - target)
        gain[~allowed] = -np.inf
        best = int(gain.argmax())
        if gain[best] > 1e-12 * max(1.0, here) * scale:
            return best
    return None


def nudge_for(model: SafetyModel, action: int, state: FloatArray, target: FloatArray) -> Nudge:
    """Return the nudge of ``action``, explained by Omega: the greedy sigma and P(sigma | action).

    For strategies that choose the action otherwise (by prediction, by planning): the nudge's
    sigma is the state change that would help most, its probability how often ``action``
    produced it in Omega (with the 95% Wilson lower bound). Without such a change, or an action
    Omega never saw, the probability is 0 and sigma the last class ("no change").
    """
    omega = model.omega
    sigma = greedy_sigma(model, state, target, omega.achievable())
    n = int(omega.transitions[action])
    if sigma is None or n == 0:
        return Nudge(action, len(model.changes.labels) - 1, 0.0, 0.0)
    c = int(omega.counts[action, sigma])
    return Nudge(action, sigma, c / n, wilson_lower_bound(c, n))
