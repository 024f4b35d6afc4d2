"""``selfstab check continuous``: the recoverability check (paper eq. 3) for continuous models.

Draws legitimate unsafe states, runs the configured strategy (the supervisor's Stabilizer, with
the strategy, nudge period and hysteresis of ``--params-file``) on a one-step model learned
from the data, and reports the share that reaches Z, the worst regions and example failures.
Exit 0 when every sample recovers, 1 when some do not (eq. 3 fails on the samples), 2 for bad
input. The grid check (``selfstab check``) searches the grid exhaustively instead.

Predictors (``--predictor``): ``nearest`` (the change of the nearest recorded transition under
the same action; needs the model's recorded transitions), ``local`` (the planner's local linear
model over those transitions), ``omega`` (Omega's mean change per action, the same everywhere).
``auto``: what the strategy itself believes: ``omega`` for the Omega-based ``greedy`` and
``lookahead``; for ``plan``, ``local`` (or ``nearest`` without the planner). On the onboarding
example (hidden velocity, data only inside Z) ``nearest`` extrapolates the sideways changes
recorded at Z's edge to states far outside and predicts 71% recovery where the deployed robot
recovered from every shove, and ``omega`` predicts 100% (docs/onboarding.md).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.recoverability import (
    ContinuousReport,
    NearestTransitionPredictor,
    OmegaMeanPredictor,
    Predictor,
    check_continuous,
)
from selfstab_ros.core.stabilizer import StabilizerConfig

PREDICTORS = ('auto', 'nearest', 'local', 'omega')
_STABILIZER_KEYS = ('strategy', 'nudge_period', 'exit_hysteresis', 'max_nudges', 'block_after',
                    'target_tolerance')


class _LocalPredictor:
    """The planner's LocalModel behind the Predictor protocol."""

    name = 'local'

    def __init__(self, local: Any) -> None:
        self.local = local

    def predict(self, states: Any, actions: Any) -> Any:
        return np.asarray(self.local.predict(states, actions), dtype=np.float64)


def recorded_transitions(model: SafetyModel) -> Any:
    """Return the model's TransitionStore (model format v2), or None."""
    store = getattr(model, 'transitions', None)
    return store if store is not None and len(store) else None


def make_predictor(model: SafetyModel, name: str, strategy: str = 'greedy') -> Predictor:
    """Return the named one-step predictor for ``model`` (``auto``: see the module docstring).

    Raises:
        ConfigError: ``nearest``/``local`` without recorded transitions.

    """
    store = recorded_transitions(model)
    if name == 'auto':
        name = 'omega'
        if strategy == 'plan' and store is not None:
            name = 'local'
    if name == 'omega':
        if int(model.omega.transitions.sum()) == 0:
            raise ConfigError('Omega is empty: the model has learned nothing yet')
        return OmegaMeanPredictor(model)
    if store is None:
        raise ConfigError(f'predictor {name!r} needs the recorded transitions of a model '
                          'learned with this version (selfstab learn); use --predictor omega')
    if name == 'nearest':
        return NearestTransitionPredictor(store.states, store.actions, store.next_states,
                                          model.metric, len(model.actions))
    from selfstab_ros.core.dynamics import LearnedDynamics
    return _LocalPredictor(LearnedDynamics.for_model(model))


def _values(path: str | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """The supervisor's values in a params file (if any), ``overrides`` (not None) winning."""
    values: dict[str, Any] = {}
    if path:
        from selfstab_ros.paramsfile import read_params, supervisor_kinds
        values = read_params(path, 'supervisor', supervisor_kinds())
    values.update({k: v for k, v in overrides.items() if v is not None})
    return values


def config_from_params(path: str | None, overrides: dict[str, Any]) -> tuple[
        StabilizerConfig, tuple[tuple[float, ...], tuple[float, ...]] | None]:
    """Return the stabilizer parameters (and a ``safe_low/high`` Z override) of a params file.

    The model itself is prepared by :func:`model_values` and the node's ``prepare_model``.
    """
    values = _values(path, overrides)
    base = StabilizerConfig()
    kwargs = {k: values.get(k, getattr(base, k)) for k in _STABILIZER_KEYS}
    safe = None
    if values.get('safe_low') or values.get('safe_high'):
        safe = (tuple(values.get('safe_low', ())), tuple(values.get('safe_high', ())))
    return StabilizerConfig(**kwargs), safe


def model_values(path: str | None, overrides: dict[str, Any]) -> tuple[str, tuple[float, ...]]:
    """Return the ``metric`` and ``metric_weights`` a params file (and overrides) give."""
    values = _values(path, overrides)
    return (str(values.get('metric', 'model')),
            tuple(float(w) for w in values.get('metric_weights', ()) or ()))


def run(model_path: str, *, params_file: str | None = None, predictor: str = 'auto',
        samples: int = 500, max_steps: int = 200, seed: int = 0,
        overrides: dict[str, Any] | None = None) -> ContinuousReport:
    """Load the model and run the check as the command does."""
    model = SafetyModel.load(model_path)
    config, safe = config_from_params(params_file, overrides or {})
    low, high = safe if safe is not None else ((), ())
    if safe is not None and (len(low) != model.dim or len(high) != model.dim):
        raise ConfigError(f'safe_low and safe_high need {model.dim} values each')
    # Z and the distance exactly as the node prepares its model (metric, metric_weights).
    from selfstab_ros.supervisor.prepare import prepare_model
    metric, weights = model_values(params_file, overrides or {})
    model = prepare_model(model, low, high, metric, weights)
    return check_continuous(model, make_predictor(model, predictor, config.strategy), config,
                            samples=samples,
                            max_steps=max_steps, seed=seed)
