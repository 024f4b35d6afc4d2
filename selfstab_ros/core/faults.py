"""Noticing an action that stopped working: its recent transitions against the learned model.

For every observed transition (s, a, s') of an action other than the ``idle`` one, the
detector measures how much of the action's *learned effect* showed up: with the learned
effect ``e = predict(s, a) - predict(s, idle)`` and the observed one ``o = s' - predict(s,
idle)``, both in units of the action's one-step residual scale, ``z = <o, e> / <e, e>``. A
working action gives z near 1 whatever the state, an action with no effect (a stuck thruster)
z near 0. An action is **broken** when the mean z of its last ``window`` uses (at least
``min_uses`` of them) falls below ``broken_below``, and works again when it rises above
``working_above`` (hysteresis). A transition no action explains (a push: a residual beyond
``gate`` scales from the played action's prediction *and* from the idle one's), one where the
played action is not ``known`` or that ends where the model does not serve, and one whose
learned effect is too small to tell (below ``min_effect`` scales) say nothing. The idle
prediction is the reference wherever the played action is known: the idle action is seldom
recorded where a policy fires its engines (a spinning lander), and asking for its support
there too left most uses of a dead engine unjudged.

One use of a working action shows z within about 1/|e| of 1 (|e|: the learned effect in
scales, many of them for a lander's side engine), so three of the last four uses suffice: a
verdict within a few uses (``lander-eval --fault`` reports the delays and false verdicts).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics_global import GlobalDynamics
from selfstab_ros.core.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FaultConfig:
    """The detector's thresholds.

    Attributes:
        window: the last uses of an action its verdict rests on.
        min_uses: uses needed before any verdict.
        broken_below: mean z under which the action is broken.
        working_above: mean z over which a broken action works again.
        gate: a residual this many scales from both predictions is a push, skipped.
        min_effect: a use whose learned effect is smaller than this (in scales) is skipped.

    """

    window: int = 4
    min_uses: int = 3
    broken_below: float = 0.4
    working_above: float = 0.7
    gate: float = 8.0
    min_effect: float = 2.0

    def __post_init__(self) -> None:
        if not 1 <= self.min_uses <= self.window:
            raise ConfigError(f'fault detector needs 1 <= min_uses <= window, got '
                              f'{self.min_uses}, {self.window}')
        if not self.broken_below < self.working_above:
            raise ConfigError('fault detector needs broken_below < working_above')
        if not (self.gate > 0 and self.min_effect >= 0):
            raise ConfigError('fault detector needs gate > 0 and min_effect >= 0')


@dataclass(frozen=True)
class FaultEvent:
    """A changed verdict: ``action`` is now ``broken`` (or works again).

    ``observed``: the detector's observation count at the change; ``mean_z``: the share of
    the learned effect its last uses showed.
    """

    action: int
    broken: bool
    observed: int
    mean_z: float


class FaultDetector:
    """Per action, the recent share of its learned effect that the world showed.

    Args:
        dynamics: the learned model the transitions are judged against.
        idle: the action that does nothing (the reference; never judged).
        config: the thresholds.

    """

    def __init__(self, dynamics: GlobalDynamics, idle: int,
                 config: FaultConfig | None = None) -> None:
        """Start with every action working and no evidence."""
        self.dynamics = dynamics
        self.idle = int(idle)
        self.config = config or FaultConfig()
        self._attrs = np.flatnonzero(dynamics.changing)
        self._z: dict[int, deque[float]] = {
            a: deque(maxlen=self.config.window) for a in range(dynamics.n_actions)}
        self.broken: set[int] = set()
        self.observed = 0
        self.skipped = 0

    def reset(self) -> None:
        """Forget every verdict and all evidence (a repaired or a new robot)."""
        for q in self._z.values():
            q.clear()
        self.broken.clear()

    def observe(self, state: FloatArray, action: int, next_state: FloatArray
                ) -> FaultEvent | None:
        """Judge one transition; return the verdict it changed, if any."""
        self.observed += 1
        z = self.share(state, action, next_state)
        if z is None:
            return None
        cfg = self.config
        q = self._z[action]
        q.append(z)
        if len(q) < cfg.min_uses:
            return None
        mean = float(np.mean(q))
        if action not in self.broken and mean < cfg.broken_below:
            self.broken.add(action)
            return FaultEvent(action, True, self.observed, mean)
        if action in self.broken and mean > cfg.working_above:
            self.broken.discard(action)
            return FaultEvent(action, False, self.observed, mean)
        return None

    def share(self, state: FloatArray, action: int, next_state: FloatArray) -> float | None:
        """Return the transition's z (the share of the learned effect seen), or None."""
        dyn, cfg = self.dynamics, self.config
        if action == self.idle or not 0 <= action < dyn.n_actions:
            return None
        s = np.asarray(state, dtype=np.float64)
        s2 = np.asarray(next_state, dtype=np.float64)
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(s2))):
            return None
        both = np.stack([s, s])
        acts = np.array([action, self.idle])
        if not bool(dyn.known(s[None], acts[:1])[0]) or not bool(dyn.served(s2[None])[0]):
            self.skipped += 1
            return None
        pred = dyn.predict(both, acts)
        idx = self._attrs
        scale = dyn.residual_scale[action, idx]
        e = dyn.spec.difference(pred[0], pred[1])[idx] / scale
        o = dyn.spec.difference(s2, pred[1])[idx] / scale
        if np.abs(o - e).max() > cfg.gate and np.abs(o).max() > cfg.gate:
            self.skipped += 1  # no action explains it: a push
            return None
        ee = float(e @ e)
        if ee < cfg.min_effect ** 2:
            return None
        return float(o @ e) / ee
