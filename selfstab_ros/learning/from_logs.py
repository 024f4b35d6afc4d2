"""Learning a SafetyModel from recorded logs, exactly as the supervisor learns online.

Placeholder: filled in by the next commit. ``merge_models`` folds learned models together.
"""
from __future__ import annotations

from collections.abc import Sequence

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.visited import VisitedStates


def _same_shape(a: SafetyModel, b: SafetyModel) -> str:
    if a.actions != b.actions:
        return f'actions differ: {list(a.actions)} vs {list(b.actions)}'
    if a.state_names != b.state_names:
        return f'state names differ: {list(a.state_names)} vs {list(b.state_names)}'
    for what, x, y in (('L', a.legitimate, b.legitimate), ('Z', a.safe, b.safe),
                       ('metric', a.metric, b.metric), ('Sigma', a.changes, b.changes)):
        if x.to_dict() != y.to_dict():
            return f'{what} differs'
    return ''


def merge_models(models: Sequence[SafetyModel]) -> SafetyModel:
    """Return one model holding the Omega counts and Psi states of all, in order.

    Learning log A then log B (the pairing restarts at each log) gives the same model as
    learning A and B apart and merging the two in that order.

    Raises:
        ConfigError: for no model, or models of different specs (actions, regions, Sigma).

    """
    if not models:
        raise ConfigError('nothing to merge: no model given')
    first = models[0]
    for i, other in enumerate(models[1:], start=2):
        why = _same_shape(first, other)
        if why:
            raise ConfigError(f'cannot merge model {i} into model 1: {why}')
    visited = VisitedStates(first.dim, first.metric, deduplicate=first.visited.deduplicate)
    visited.add_many(first.visited.states)
    merged = SafetyModel(first.actions, first.legitimate, first.safe, first.metric,
                         first.omega.copy(), visited, first.state_names, dict(first.metadata))
    for other in models[1:]:
        merged.omega = merged.omega.merge(other.omega)
        merged.visited.add_many(other.visited.states)
    merged.metadata['merged_from'] = len(models)
    return merged

