"""From parameters and a model to a ready supervision: the one setup the node and offline share.

:func:`build` turns :class:`SupervisorParams`, a loaded :class:`SafetyModel` and the command
values (``commands.*``) into a :class:`Supervision`: the prepared model (``safe_low`` /
``safe_high``, ``metric`` / ``metric_weights`` applied), the state and nominal adapters
(quantization, twist limits), the command values and what the stop and hold commands amount
to, and factories for the stabilizer and the :class:`Arbiter`. The node calls it with its
declared parameters; the what-if and learning from logs call it with the same
``--params-file`` (:func:`from_params_file`), so they decide alike; the node, the what-if and
learning from logs read every input through its
:class:`~selfstab_ros.supervisor.inputs.InputReader` (``input_reader()``). Pure: no rclpy, no
message package.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfstab_ros.core.dynamics_global import parse_bound
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.core.strategies import make_strategy
from selfstab_ros.core.strategies.cost import SafetyTerm
from selfstab_ros.core.strategies.plan import PlannerConfig
from selfstab_ros.core.strategies.shield import ShieldConfig
from selfstab_ros.core.strategies.value import ValueConfig
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor.adapters import (
    STAMPED_STATE_TYPES,
    IndexNominalAdapter,
    Quantizer,
    StateAdapter,
    TwistNominalAdapter,
    make_state_adapter,
    twist_limits,
)
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Command, Kind
from selfstab_ros.supervisor.inputs import InputReader
from selfstab_ros.supervisor.params import SupervisorParams

Lookup = Callable[[str, Any, str], Any]


def model_metric(model: SafetyModel, name: str = 'model',
                 weights: Sequence[float] = ()) -> Metric:
    """Return the distance the ``metric`` and ``metric_weights`` parameters give over ``model``.

    ``name`` ``model`` keeps the model file's p-norm; empty ``weights`` keep its weights. The
    one place the node, the what-if, learning from logs, the twin and lander-eval get it.

    Raises:
        ConfigError: naming ``metric_weights`` for weights that are not one per state value,
            finite and >= 0 with one > 0; naming ``metric`` for an unknown name.

    """
    reason = supervisor_params.check_metric_weights(weights)
    if reason:
        raise ConfigError(reason)
    if weights and len(weights) != model.dim:
        raise ConfigError(f'metric_weights needs {model.dim} values (one per state value '
                          f'{list(model.state_names)}), got {len(weights)}')
    if name not in supervisor_params.METRIC_CHOICES:
        raise ConfigError(f'metric must be one of {list(supervisor_params.METRIC_CHOICES)}, '
                          f'got {name!r}')
    current = model.metric
    chosen = current.name if name == 'model' else name
    return Metric.named(chosen, tuple(weights) if weights else current.weights)


def prepare_model(model: SafetyModel, safe_low: tuple[float, ...],
                  safe_high: tuple[float, ...], metric: str = 'model',
                  metric_weights: Sequence[float] = ()) -> SafetyModel:
    """Return the model with Z the box ``safe_low..safe_high`` (when given), distance set.

    The distance is :func:`model_metric` of ``metric`` and ``metric_weights``.

    Raises:
        ConfigError: for bounds of the wrong length, or a metric that does not fit the model.

    """
    distance = model_metric(model, metric, metric_weights)
    if safe_low or safe_high:
        if len(safe_low) != model.dim or len(safe_high) != model.dim:
            raise ConfigError(f'safe_low and safe_high need {model.dim} values each, got '
                              f'{len(safe_low)} and {len(safe_high)}')
        model = model.with_regions(safe=Box.from_bounds(safe_low, safe_high))
    return model if distance == model.metric else model.with_regions(metric=distance)


def prepare(p: SupervisorParams, model: SafetyModel) -> SafetyModel:
    """Return ``model`` prepared by the parameters that change it: Z box and distance."""
    return prepare_model(model, p.safe_low, p.safe_high, p.metric, p.metric_weights)


def stabilizer_config(p: SupervisorParams) -> StabilizerConfig:
    """Return the stabilizer's parameters."""
    return StabilizerConfig(p.strategy, p.nudge_period, p.exit_hysteresis, p.max_nudges,
                            p.block_after, target_tolerance=p.target_tolerance)


def planner_config(p: SupervisorParams, model: SafetyModel) -> PlannerConfig:
    """Return the ``plan`` strategy's parameters (``plan.*``) for ``model``.

    A ``plan.safety`` attribute is a name of ``model.state_names`` or an index.

    Raises:
        ConfigError: naming the ``plan.*`` key of a value that does not fit.

    """
    c = p.plan
    names = list(model.state_names)
    terms = []
    for entry in c.safety:
        attribute, low, high, weight = supervisor_params.parse_safety_term(entry)
        if attribute not in names:
            index = int(attribute) if attribute.lstrip('-').isdigit() else -1
            if not 0 <= index < len(names):
                raise ConfigError(f'plan.safety entry {entry!r}: attribute {attribute!r} is '
                                  f'neither one of {names} nor an index 0..{len(names) - 1}')
            attribute = names[index]
        terms.append(SafetyTerm(attribute, low, high, weight))
    if c.min_neighbors > c.neighbors:
        raise ConfigError(f'plan.min_neighbors = {c.min_neighbors} must be <= plan.neighbors '
                          f'= {c.neighbors}')
    try:
        return PlannerConfig(
            horizon=c.horizon, hold=c.hold, k=c.neighbors,
            radius=c.radius if c.radius > 0 else float('inf'), min_neighbors=c.min_neighbors,
            ridge=c.ridge, fit=c.fit, eps=c.eps, trim=c.trim, path_weight=c.path_weight,
            illegitimate_penalty=c.illegitimate_penalty, safety_terms=tuple(terms),
            rebuild_growth=c.rebuild_growth, between=c.between, tail=c.tail,
            nominal_margin=c.nominal_margin if c.nominal_margin >= 0 else None,
            nominal_rollout=c.nominal_rollout, refit_depth=c.refit_depth,
            policy_k=c.policy_k, policy_capacity=c.policy_capacity,
            policy_rebuild=c.policy_rebuild, nominal_progress=c.nominal_progress)
    except ConfigError as exc:
        raise ConfigError(f'plan.*: {exc}') from None


def value_config(p: SupervisorParams, model: SafetyModel) -> ValueConfig:
    """Return the ``value`` strategy's parameters (``value.*``) for ``model``.

    Raises:
        ConfigError: naming the ``value.*`` key of a value that does not fit.

    """
    c = p.value
    try:
        config = ValueConfig(grid=c.grid, hold=c.hold, lookahead=c.lookahead)
        config.axes_for(model)
    except ConfigError as exc:
        raise ConfigError(f'value.*: {exc}') from None
    return config


def shield_config(p: SupervisorParams, model: SafetyModel) -> ShieldConfig:
    """Return the ``shield`` strategy's parameters (``shield.*``) for ``model``.

    The attributes named in ``shield.depends_on``, ``shield.angles`` and ``shield.serves``
    must be the model's; the rest of :class:`ShieldConfig` keeps its documented defaults.

    Raises:
        ConfigError: naming the ``shield.*`` key of a value that does not fit.

    """
    c = p.shield
    names = list(model.state_names)
    for key, given in (('depends_on', c.depends_on), ('angles', c.angles),
                       ('serves', tuple(parse_bound(b)[0] for b in c.serves))):
        wrong = [n for n in given if n not in names]
        if wrong:
            raise ConfigError(f'shield.{key}: {wrong} are not state attributes (one of '
                              f'{names})')
    outside = [n for n in c.angles if n not in c.depends_on]
    if outside:
        raise ConfigError(f'shield.angles: {outside} must be in shield.depends_on too')
    try:
        return ShieldConfig(horizon=c.horizon, samples=c.samples, depends_on=c.depends_on,
                            angles=c.angles, serves=c.serves, faults=c.faults,
                            fault_response=c.fault_response,
                            keep_nominal=c.keep_nominal)
    except ConfigError as exc:
        raise ConfigError(f'shield.*: {exc}') from None


def arbiter_config(p: SupervisorParams, stop_action: int | None = None,
                   hold_action: int | None = None) -> ArbiterConfig:
    """Return the arbiter's parameters."""
    return ArbiterConfig(
        trigger=p.trigger, state_timeout_ns=int(p.state_timeout * 1e9),
        nominal_timeout_ns=int(p.nominal_timeout * 1e9), between_nudges=p.between_nudges,
        max_stamp_ahead_ns=int(p.max_stamp_ahead * 1e9), stamp_jump_ns=int(p.stamp_jump * 1e9),
        stop_action=stop_action, hold_action=hold_action)


def _matching(commands: dict[str, Any], actions: tuple[str, ...], key: str) -> int | None:
    target = np.asarray(commands[key])
    return next((i for i, a in enumerate(actions)
                 if np.array_equal(np.asarray(commands[a]), target)), None)


@dataclass
class Supervision:
    """Everything built from parameters and a model (see the module docstring)."""

    params: SupervisorParams
    model: SafetyModel
    actions: tuple[str, ...]
    commands: dict[str, Any]
    state_adapter: StateAdapter
    nominal_adapter: Any
    stop_action: int | None
    hold_action: int | None

    def input_reader(self) -> InputReader:
        """Return how the supervisor reads its inputs now (header checks of ``params``)."""
        p = self.params
        return InputReader(
            self.state_adapter, self.nominal_adapter,
            state_frame_id=p.state_frame_id if p.state_type in STAMPED_STATE_TYPES else None,
            nominal_frame_id=p.nominal_frame_id if p.nominal_type == 'twist_stamped' else None,
            index_payload=p.nominal_type == 'int32' or p.cmd_type == 'int32')

    def new_stabilizer(self) -> Stabilizer:
        """Return a fresh stabilizer over the prepared model (its strategy's ``<name>.*``)."""
        config = stabilizer_config(self.params)
        strategy = None
        if config.strategy == 'plan':
            strategy = make_strategy('plan', self.model,
                                     config=planner_config(self.params, self.model))
        elif config.strategy == 'value':
            strategy = make_strategy('value', self.model,
                                     config=value_config(self.params, self.model))
        elif config.strategy == 'shield':
            strategy = make_strategy('shield', self.model,
                                     config=shield_config(self.params, self.model))
        return Stabilizer(self.model, config, strategy)

    def arbiter_config(self) -> ArbiterConfig:
        """Return the arbiter's parameters."""
        return arbiter_config(self.params, self.stop_action, self.hold_action)

    def new_arbiter(self, *, active: bool = True) -> Arbiter:
        """Return an arbiter with a fresh stabilizer (active: supervising, as after autostart)."""
        arbiter = Arbiter(self.arbiter_config(), self.new_stabilizer())
        arbiter.set_enabled(self.params.enabled)
        arbiter.set_learning(self.params.learning)
        arbiter.set_active(active, 'active' if active else 'inactive: configured')
        return arbiter

    def read_nominal(self, msg: Any, *, raw: bool = False) -> tuple[int | None, Any]:
        """Return ``(action, payload)`` of a nominal message (``raw``: its CDR bytes).

        See :meth:`InputReader.nominal_value`; ``input_reader().nominal(msg)`` is the reading
        that never raises (with the header check).

        Raises:
            AdapterError: for a malformed, unknown or out-of-limits command.

        """
        return self.input_reader().nominal_value(msg, raw=raw)

    def command_value(self, command: Command) -> Any:
        """Return what a command publishes: the Int32 value or the twist 6-tuple."""
        if command.kind is Kind.NOMINAL:
            payload = command.payload
            if isinstance(payload, np.ndarray):
                return tuple(float(v) for v in payload)
            value = self.commands['stop'] if payload is None else self.commands[
                self.actions[int(payload)]]
        elif command.kind is Kind.ACTION and command.action is not None:
            value = self.commands[self.actions[command.action]]
        elif command.kind is Kind.HOLD:
            value = self.commands['hold']
        else:
            value = self.commands['stop']
        return tuple(float(v) for v in value) if isinstance(value, np.ndarray) else int(value)


#: parameters whose change rebuilds the stabilizer / the arbiter's configuration
STABILIZER_PARAMS = ('strategy', 'nudge_period', 'exit_hysteresis', 'max_nudges',
                     'block_after', 'target_tolerance', *supervisor_params.PLAN_PARAMS,
                     *supervisor_params.SHIELD_PARAMS)
ARBITER_PARAMS = ('state_timeout', 'nominal_timeout', 'between_nudges', 'max_stamp_ahead',
                  'stamp_jump')


def apply_changes(supervision: Supervision | None, arbiter: Arbiter, p: SupervisorParams,
                  changes: Mapping[str, Any], *, learn: bool = True) -> None:
    """Apply accepted runtime parameter changes (``p`` holds them) to a running arbiter.

    What the node does after a parameter change and the what-if at a recorded one:
    ``enabled``, ``learning`` (``learn``: whether learning may start; the node learns only
    into a model of its own), the arbiter's timeouts and stamp limits, the stabilizer's
    parameters (a new stabilizer, once the running recovery ends).

    Raises:
        SelfStabError: the new stabilizer parameters do not fit the model.

    """
    if 'enabled' in changes:
        arbiter.set_enabled(p.enabled)
    if 'learning' in changes:
        arbiter.set_learning(p.learning and learn)
    if any(name in changes for name in ARBITER_PARAMS):
        arbiter.set_config(arbiter_config(
            p, supervision.stop_action if supervision else None,
            supervision.hold_action if supervision else None))
    if supervision is not None:
        supervision.params = p
        if any(name in changes for name in STABILIZER_PARAMS):
            arbiter.set_stabilizer(supervision.new_stabilizer())


def build(p: SupervisorParams, model: SafetyModel, lookup: Lookup) -> Supervision:
    """Build the supervision of parameters ``p`` over ``model``.

    ``lookup(name, default, description)`` gives a ``commands.*`` value (the node declares
    them; :func:`from_params_file` reads them from the file).

    Raises:
        ConfigError: for parameters that do not fit the model (actions, bounds, fields, ...).

    """
    actions = tuple(model.actions)
    if p.actions and tuple(p.actions) != actions:
        raise ConfigError(f"parameter actions {list(p.actions)} differ from the model's "
                          f'{list(actions)}')
    prepared = prepare(p, model)
    planner_config(p, prepared)  # plan.* must fit the model whatever the strategy now
    value_config(p, prepared)  # and value.*
    shield_config(p, prepared)  # and shield.*
    quantizer = Quantizer.build(p.state_cell_size, p.state_origin, prepared.dim)
    state_adapter = make_state_adapter(p.state_type, prepared.dim, p.state_fields, quantizer)
    commands = supervisor_params.resolve_commands(lookup, actions, p.cmd_type)
    if p.nominal_type == 'int32':
        nominal: Any = IndexNominalAdapter(len(actions))
    else:
        twists = (commands if p.cmd_type != 'int32'
                  else supervisor_params.resolve_commands(lookup, actions, 'twist'))
        action_twists = np.array([twists[a] for a in actions])
        everything = np.array([twists[k] for k in supervisor_params.command_names(actions)])
        lin, ang = twist_limits(everything, p.max_linear, p.max_angular)
        nominal = TwistNominalAdapter(action_twists, p.twist_tolerance,
                                      stamped=p.nominal_type == 'twist_stamped',
                                      max_linear=lin, max_angular=ang,
                                      clamp=p.twist_limits == 'clamp')
    return Supervision(p, prepared, actions, commands, state_adapter, nominal,
                       _matching(commands, actions, 'stop'), _matching(commands, actions, 'hold'))


def from_params_file(path: str | os.PathLike[str], model: SafetyModel | None = None, *,
                     node_name: str = 'supervisor') -> Supervision:
    """Build the supervision a node started with ``--params-file path`` would have.

    ``model`` defaults to the file's ``model_path`` (resolved as the node does).

    Raises:
        ConfigError: for a bad parameter file; ModelFormatError: for a bad model file.

    """
    p, flat = supervisor_params.load_params_file(path, node_name)
    if model is None:
        if not p.model_path:
            raise ConfigError(f'{path}: model_path is empty; give the model')
        model = SafetyModel.load(resolve_model_path(p.model_path))
    return build(p, model, lambda name, default, _: flat.get(name, default))


def resolve_model_path(path: str) -> str:
    """Return the model file to load for ``path`` (:func:`selfstab_ros.resources.find`).

    A relative path is tried from the working directory, then ``$SELFSTAB_DATA``, the
    checkout and the installed package share; when it is nowhere the path comes back as given,
    so loading it fails with the model loader's one-line ``ModelFormatError`` naming it.
    """
    from selfstab_ros import resources
    try:
        return str(resources.find(path, cwd=True))
    except resources.ResourceNotFoundError:
        return path
