"""``selfstab check continuous``: the recoverability check (paper eq. 3) for continuous models.

Draws legitimate unsafe states and runs the supervisor's own decision rule from each: the
arbiter and stabilizer the node builds from its ``--params-file`` and ``-p name:=value``
overrides (the same set-up, ``supervisor/prepare.py``: Z and the metric as the node prepares
them, the strategy with its ``plan.*`` / ``value.*`` parameters, the nudge period, hysteresis
and budget), stepped on a one-step model learned from the data. It reports the share that
reaches Z, where data is missing, the worst regions and example failures. Exit 0 when every
sample recovers, 1 when some do not (eq. 3 fails on the samples), 2 for bad input. The grid
check (``selfstab check``) searches the grid exhaustively instead.

A step the model does not know (fewer than ``dynamics.min_support`` recorded transitions of
the action within ``dynamics.radius``) counts as not recovered: the check does not guess where
there is no data. The stop and hold commands step the model under the action they equal (a
``brake`` action whose twist is the stop command's); when they equal none, such a step ends
the sample unrecovered. Starts: the attributes L bounds uniformly in L outside Z, angles
(``dynamics.angles``) in [-pi, pi), the unbounded ones (velocities) as in a recorded state.

Predictors (``--predictor``): ``local`` (the model's learned dynamics: the spec's
``dynamics:``, else the ``plan.*`` neighbours and radius, where ``plan.radius: 0`` means one
spread of the recorded states here: the planner may extrapolate, the check does not),
``nearest`` (the change of the nearest recorded transition under the same action), ``global``
(the shield's model: one fit per action over the whole record in the same feature space, its
``shield.serves`` bounds, known inside each action's recorded support), ``omega`` (Omega's mean
change per action, the same everywhere: it claims to know every state). ``auto``: ``global``
for ``strategy: shield`` (what it plans on), else ``local`` for a model with recorded
transitions, else ``omega``. A robot whose actions do the same everywhere says so in its spec
(``dynamics: {depends_on: []}``): its ``local`` model is then each action's mean change, known
wherever the action was recorded.

Starts (``--starts``): ``box`` draws them as above; ``recorded`` takes them from the recorded
transitions' states in L outside Z (where the robot has really been: a lander pushed off its
course flies at speeds and tilts no uniform draw in L meets the data at), at random without
repetition. The report names the sampling either way.

No nominal is known outside Z: a strategy that keeps the nominal where it is predicted to
come back (``shield.keep_nominal``) is checked on its backups alone.
"""
from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.coverage import UNDECLARED_RADIUS
from selfstab_ros.core.dynamics import LearnedDynamics
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.recoverability_continuous import (
    CommandActions,
    ContinuousReport,
    Control,
    DynamicsPredictor,
    NearestTransitionPredictor,
    OmegaMeanPredictor,
    Predictor,
    check_continuous,
    recorded_starts,
)

PREDICTORS = ('auto', 'nearest', 'local', 'global', 'omega')
#: ``--starts`` values (see the module docstring)
STARTS = ('box', 'recorded')
#: the ``local`` predictor's support radius when neither the spec nor ``plan.radius`` gives
#: one: one spread (std) of the recorded states, in every attribute together
CHECK_RADIUS = UNDECLARED_RADIUS


class ArbiterController:
    """The node's arbiter as the check's controller: one lock-step control step per state.

    The trigger is lock-step (``state``: one decision per state, the rule unchanged),
    supervision is enabled and learning off; no nominal is known outside Z.
    """

    def __init__(self, supervision: Any) -> None:
        """Build a fresh arbiter of ``supervision`` (``prepare.Supervision``)."""
        arbiter = supervision.new_arbiter()
        arbiter.set_config(replace(arbiter.config, trigger='state'))
        arbiter.set_enabled(True)
        arbiter.set_learning(False)
        self.arbiter = arbiter
        self.model: SafetyModel = supervision.model
        self.strategy = str(supervision.params.strategy)

    def reset(self) -> None:
        """Forget the inputs and the running recovery."""
        self.arbiter.reset()

    def control(self, state: NDArray[np.float64]) -> Control:
        """The arbiter's command at ``state``, as a control."""
        command = self.arbiter.step(state, None)
        kind = command.kind.value
        if kind == 'action':
            return Control('action', command.action)
        if kind == 'nominal':
            return Control('nominal', None, command.reason)
        return Control('hold' if kind == 'hold' else 'stop', None, command.reason)


def parse_rules(rules: list[str] | None) -> dict[str, Any]:
    """Return ``-p name:=value`` rules as typed overrides (rcl's typing; one-line errors)."""
    if not rules:
        return {}
    from selfstab_ros.paramsfile import overrides_of
    from selfstab_ros.supervisor import params as supervisor_params
    return overrides_of(rules, supervisor_params.kinds(), 'supervisor')


def supervision_for(model: SafetyModel, params_file: str | os.PathLike[str] | None,
                    overrides: dict[str, Any] | None = None) -> Any:
    """The node's supervision over ``model``: its params file, ``overrides`` (-p) winning.

    Raises:
        ConfigError: a bad params file or value, or parameters that do not fit the model.

    """
    from selfstab_ros.supervisor import params as supervisor_params
    from selfstab_ros.supervisor.prepare import build
    flat: dict[str, Any] = {}
    source = 'parameters'
    if params_file:
        from selfstab_ros.paramsfile import read_params
        read_params(params_file, 'supervisor', supervisor_params.kinds())  # what rcl refuses
        flat = supervisor_params.read_params_file(params_file)
        source = str(params_file)
    flat.update({k: v for k, v in (overrides or {}).items() if v is not None})
    p = supervisor_params.params_from_values(flat, source)
    return build(p, model, lambda name, default, _: flat.get(name, default))


def make_predictor(model: SafetyModel, name: str, plan: Any = None,
                   shield: Any = None) -> Predictor:
    """Return the named one-step predictor for ``model`` (``auto``: the module docstring).

    ``plan``: the ``plan.*`` parameters (``PlanParams``), the learned dynamics' neighbours,
    radius and support when the model spec declares no ``dynamics:``; ``shield``: the
    strategy's :class:`~selfstab_ros.core.strategies.shield.ShieldConfig` when it runs the
    shield (its feature space and served bounds make the ``global`` model).

    Raises:
        ConfigError: ``nearest``/``local`` without recorded transitions, an empty Omega.

    """
    store = model.transitions if len(model.transitions) else None
    if name == 'auto':
        name = ('global' if store is not None and shield is not None
                else 'local' if store is not None else 'omega')
    if name == 'omega':
        if int(model.omega.transitions.sum()) == 0:
            raise ConfigError('Omega is empty: the model has learned nothing yet')
        return OmegaMeanPredictor(model)
    if store is None:
        raise ConfigError(f'predictor {name!r} needs the recorded transitions of a model '
                          'learned with this version (selfstab learn); use --predictor omega')
    if name == 'global':
        from selfstab_ros.core.recoverability_continuous import GlobalPredictor
        from selfstab_ros.core.strategies.shield import ShieldConfig, shield_dynamics
        return GlobalPredictor(shield_dynamics(model, shield or ShieldConfig()), model.actions)
    if name == 'nearest':
        return NearestTransitionPredictor(store.states, store.actions, store.next_states,
                                          model.metric, len(model.actions), model.angle_mask)
    options: dict[str, Any] = {'radius': CHECK_RADIUS}
    if plan is not None:
        options = {'k': plan.neighbors, 'min_support': plan.min_neighbors, 'ridge': plan.ridge,
                   'fit': plan.fit,
                   'radius': plan.radius if plan.radius > 0 else CHECK_RADIUS}
    return DynamicsPredictor(LearnedDynamics.for_model(model, **options), model.actions)


def run(model_path: str, *, params_file: str | None = None, predictor: str = 'auto',
        samples: int = 500, max_steps: int = 200, seed: int = 0,
        overrides: dict[str, Any] | None = None, start_from: str = 'box') -> ContinuousReport:
    """Load the model and run the check as the command does (``overrides``: ``-p`` values)."""
    return check_model(SafetyModel.load(model_path), params_file=params_file,
                       predictor=predictor, samples=samples, max_steps=max_steps, seed=seed,
                       overrides=overrides, start_from=start_from)


def check_model(model: SafetyModel, *, params_file: str | os.PathLike[str] | None = None,
                predictor: str = 'auto', samples: int = 500, max_steps: int = 200,
                seed: int = 0, overrides: dict[str, Any] | None = None,
                starts: Any = None, start_from: str = 'box') -> ContinuousReport:
    """Check a loaded model under the node's decision rule (see the module docstring).

    ``starts``: the start states (default: ``samples`` drawn as ``start_from``, one of
    :data:`STARTS`, says).

    Raises:
        ConfigError: a bad params file or value, an unknown ``start_from``, no recorded
            state outside Z to start from.

    """
    return check_supervision(supervision_for(model, params_file, overrides),
                             predictor=predictor, samples=samples, max_steps=max_steps,
                             seed=seed, starts=starts, start_from=start_from)


def check_supervision(supervision: Any, *, predictor: str = 'auto', samples: int = 500,
                      max_steps: int = 200, seed: int = 0, starts: Any = None,
                      start_from: str = 'box') -> ContinuousReport:
    """Check the node's decision rule of ``supervision`` (``prepare.Supervision``).

    What :func:`check_model` does once the supervision is built; experiments that build the
    node's supervision themselves check with it (e.g. from the excursions they played).

    Raises:
        ConfigError: an unknown ``start_from``, no recorded state outside Z to start from.

    """
    from selfstab_ros.supervisor.prepare import shield_config
    if start_from not in STARTS:
        raise ConfigError(f'starts must be one of {list(STARTS)}, got {start_from!r}')
    controller = ArbiterController(supervision)
    prepared = supervision.model
    shield = (shield_config(supervision.params, prepared)
              if supervision.params.strategy == 'shield' else None)
    pred = make_predictor(prepared, predictor, supervision.params.plan, shield)
    behaviour = len(prepared.actions) if pred.name == 'local' else None
    commands = CommandActions(supervision.stop_action, supervision.hold_action, behaviour)
    how = None
    if starts is None and start_from == 'recorded':
        starts, how = recorded_starts(prepared, samples, seed)
    return check_continuous(prepared, pred, controller, samples=samples, max_steps=max_steps,
                            seed=seed, commands=commands, strategy=controller.strategy,
                            starts=starts, sampling=how)
