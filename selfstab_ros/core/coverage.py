"""How well recorded transitions cover Z's surroundings: where the learned dynamics know.

A model learned from driving inside Z holds no transitions outside it; whether that matters
depends on what the dynamics depend on (the spec's ``dynamics:``): a base's motion does not
depend on where it is, so its drive inside Z covers the same velocities outside. This asks the
model's :class:`~selfstab_ros.core.dynamics.LearnedDynamics` at states drawn as the check draws
them (L outside Z, angles all round, the unbounded attributes as recorded) whether each action
is known there, and names where it is not, so a user knows what to record before deploying.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from selfstab_ros.core.dynamics import LearnedDynamics
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.recoverability_continuous import sample_starts

#: the support radius of a spec that declares none (one spread of the recorded states)
UNDECLARED_RADIUS = 1.0


@dataclass(frozen=True)
class Coverage:
    """Where the learned dynamics know each action, over sampled legitimate unsafe states.

    Attributes:
        samples: states drawn.
        every_action: share of them where every action is known.
        pairs: share of (state, action) pairs known.
        per_action: (action, share of states where it is known).
        missing: (where data is missing, count), most first.
        radius: the support radius used (feature units).

    """

    samples: int
    every_action: float
    pairs: float
    per_action: tuple[tuple[str, float], ...]
    missing: tuple[tuple[str, int], ...]
    radius: float

    def to_text(self, limit: int = 4) -> str:
        """One paragraph: the shares and where to record more."""
        lines = [f"coverage of Z's surroundings by the recorded transitions: "
                 f'{100 * self.every_action:.0f}% of {self.samples} sampled legitimate unsafe '
                 f'states have data for every action ({100 * self.pairs:.0f}% of state-action '
                 'pairs): ' + ', '.join(f'{a} {100 * s:.0f}%' for a, s in self.per_action)]
        if self.missing:
            lines.append(f'  no transitions within {self.radius:g} of these regions; record '
                         'driving there:')
            lines += [f'    {where}: {n}' for where, n in self.missing[:limit]]
        return '\n'.join(lines)


def coverage(model: SafetyModel, samples: int = 200, seed: int = 0) -> Coverage | None:
    """The coverage of ``model``'s surroundings of Z, or None (no transitions, no box L).

    The learned dynamics are the spec's (``dynamics:``); without the key, every attribute
    counts and the radius is :data:`UNDECLARED_RADIUS`.
    """
    if len(model.transitions) == 0 or len(model.actions) == 0:
        return None
    radius = math.inf if model.dynamics.declared else UNDECLARED_RADIUS
    try:
        starts, _ = sample_starts(model, samples, seed)
    except Exception:  # noqa: BLE001 -- no box to sample (cells, Z covers L): not reported
        return None
    dynamics = LearnedDynamics.for_model(model, radius=radius)
    n_actions = len(model.actions)
    rows = np.repeat(starts, n_actions, axis=0)
    acts = np.tile(np.arange(n_actions, dtype=np.int64), len(starts))
    known = dynamics.known(rows, acts).reshape(len(starts), n_actions)
    missing: dict[str, int] = {}
    for i, j in zip(*np.nonzero(~known)):
        label = f'{dynamics.missing_region(starts[i], int(j))} ({model.actions[j]})'
        missing[label] = missing.get(label, 0) + 1
    return Coverage(len(starts), float(known.all(axis=1).mean()), float(known.mean()),
                    tuple((a, float(known[:, k].mean())) for k, a in enumerate(model.actions)),
                    tuple(sorted(missing.items(), key=lambda kv: (-kv[1], kv[0]))),
                    dynamics.radius)
