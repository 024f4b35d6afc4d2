"""Recovery strategies: how a stabilizing nudge is chosen while Z fails and L holds.

* ``greedy``: the paper's Algorithm 1 literally. sigma = argmin_{j in Sigma} d(s + j, eta), then
  the action argmax_a P(sigma | a) from Omega. It stalls when a wall blocks the chosen move:
  Omega is per action, so the blocked move (Delta = 0) is chosen again and again.
* ``field``: for grids. A distance-to-safety field by multi-source BFS from the visited safe
  states over the moves Omega knows, inside L; ``block_after`` nudges in a row that changed
  nothing mark that edge blocked, a move seen to succeed opens it again, and the field is
  replanned (D*-Lite in spirit, recomputed since grids are small). In a maze (walls block both
  ways) it recovers wherever a path to a visited safe state exists.
* ``lookahead``: for continuous states. One-step prediction ``s + mean Delta(a)`` from Omega's
  per-action mean change; the action whose prediction is nearest to eta.
* ``plan``: state-conditioned planning on the recorded transitions (``plan.py``).
* ``value``: a value function of steps to Z on a grid under the learned dynamics (``value.py``).
* ``shield``: long-horizon model predictive shielding with closed-loop backups learned from
  the recorded transitions, and a detector of actions that stopped working (``shield.py``).
"""
from __future__ import annotations

from typing import Any

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, CellSet
from selfstab_ros.core.strategies.base import (
    NominalAwareStrategy,
    NominalRecorder,
    Nudge,
    RecoveryStrategy,
    TransitionWitness,
)
from selfstab_ros.core.strategies.field import FieldStrategy
from selfstab_ros.core.strategies.greedy import GreedyStrategy
from selfstab_ros.core.strategies.lookahead import LookaheadStrategy
from selfstab_ros.core.strategies.plan import Plan, PlannerConfig, PlanStrategy
from selfstab_ros.core.strategies.shield import ShieldConfig, ShieldStrategy
from selfstab_ros.core.strategies.value import (
    GridAxis,
    ValueConfig,
    ValueStrategy,
    grid_problem,
)

STRATEGIES = ('greedy', 'field', 'lookahead', 'plan', 'value', 'shield')
#: strategies that read Omega's per-action mean change, the same in every state
STATE_BLIND = ('greedy', 'lookahead')


def strategy_problem(name: str, model: SafetyModel, **options: Any) -> str | None:
    """Return why strategy ``name`` cannot serve ``model``, or None when it can.

    An unknown name is a problem too. The check is cheap (no field, index or grid is built);
    ``options`` are :func:`make_strategy`'s (``value``'s ``config`` sizes its grid).
    """
    if name not in STRATEGIES:
        return f'unknown strategy {name!r}; choose one of {list(STRATEGIES)}'
    dynamics = model.dynamics
    if name in STATE_BLIND and dynamics.state_dependent:
        what = ', '.join(dynamics.depends_on) or 'the heading'
        return (f'{name} uses one mean change per action for the whole state space, but the '
                f'model spec says the dynamics depend on {what} (dynamics:); use plan or value')
    if name == 'value':
        config = options.get('config')
        return grid_problem(model, config if isinstance(config, ValueConfig) else ValueConfig())
    if name == 'shield':
        config = options.get('config')
        return (config if isinstance(config, ShieldConfig) else ShieldConfig()).problem(model)
    if name == 'field':
        if model.changes.to_dict().get('type') != 'grid':
            return 'the field strategy needs a grid state-change set (Sigma of integer moves)'
        legit = model.legitimate
        if isinstance(legit, Box):
            if not legit.bounded:
                return 'the field strategy needs a bounded legitimate box'
        elif not isinstance(legit, CellSet):
            return 'the field strategy needs L as a Box or a CellSet'
    return None


def strategies_for(model: SafetyModel) -> tuple[str, ...]:
    """Return the names in :data:`STRATEGIES` that can serve ``model``, in that order."""
    return tuple(name for name in STRATEGIES if strategy_problem(name, model) is None)


def make_strategy(name: str, model: SafetyModel, **options: Any) -> RecoveryStrategy:
    """Build a strategy by name, one of :data:`STRATEGIES`.

    Raises:
        ConfigError: for an unknown name, a strategy that cannot serve ``model`` (see
            :func:`strategy_problem`) or options the strategy does not take.

    """
    problem = strategy_problem(name, model, **options)
    if problem is not None:
        raise ConfigError(problem)
    try:
        if name == 'greedy':
            return GreedyStrategy(model, **options)
        if name == 'field':
            return FieldStrategy(model, **options)
        if name == 'lookahead':
            return LookaheadStrategy(model, **options)
        if name == 'plan':  # state-conditioned planning on recorded transitions
            return PlanStrategy(model, **options)
        if name == 'value':  # a value function on a grid under the learned dynamics
            return ValueStrategy(model, **options)
        if name == 'shield':  # long-horizon backups checked on the global learned model
            return ShieldStrategy(model, **options)
    except TypeError as exc:
        raise ConfigError(f'bad options for strategy {name!r}: {exc}') from None
    raise ConfigError(f'unknown strategy {name!r}; choose one of {list(STRATEGIES)}')


__all__ = [
    'STRATEGIES', 'FieldStrategy', 'GreedyStrategy', 'LookaheadStrategy', 'NominalAwareStrategy',
    'NominalRecorder', 'Nudge', 'Plan', 'PlanStrategy', 'PlannerConfig', 'RecoveryStrategy',
    'STATE_BLIND', 'GridAxis', 'ShieldConfig', 'ShieldStrategy', 'TransitionWitness',
    'ValueConfig', 'ValueStrategy', 'make_strategy', 'strategies_for', 'strategy_problem',
]
