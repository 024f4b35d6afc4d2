"""The supervisor's parameters: declared once with descriptors, gathered into one typed value.

``PARAMETERS`` is the schema (name, default, range or choices, description, read-only);
``declare`` declares it on a node and returns a frozen :class:`SupervisorParams`. ``check``
validates a proposed runtime change (choices and ranges; rclpy also enforces ranges, types and
read-only from the descriptors). The per-action command values (``commands.<name>``) depend on
the action names and the output type, so ``declare_commands`` declares them separately.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from selfstab_ros.adapters import COMMAND_TYPES, STATE_TYPES, TWIST_FIELDS
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.stabilizer import StabilizerConfig
from selfstab_ros.core.strategies import STRATEGIES

_BIG = 1e9
_CORE = StabilizerConfig()
RELIABILITIES = ('reliable', 'best_effort')
QOS_TOPICS = ('state', 'nominal', 'cmd', 'events', 'diagnostics')


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default (its type), description, constraints."""

    name: str
    default: Any
    description: str
    read_only: bool = False
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    array_type: str = ''  # 'string' or 'double' for list parameters (their default may be [])


def _qos_specs() -> list[ParamSpec]:
    out = []
    for topic in QOS_TOPICS:
        out.append(ParamSpec(f'qos.{topic}.reliability', 'reliable',
                             f'QoS reliability of the {topic} topic', True,
                             choices=RELIABILITIES))
        out.append(ParamSpec(f'qos.{topic}.depth', 10, f'QoS history depth of the {topic} topic',
                             True, 1, 10000))
    return out


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('model_path', '', 'SafetyModel .npz loaded on configure (regions, Omega, Psi)'),
    ParamSpec('save_path', '', '~/save_model writes here; empty: model_path'),
    ParamSpec('autostart', True, 'configure and activate by itself at start (no lifecycle '
              'manager needed)', True),
    ParamSpec('trigger', 'timer', 'timer: publish cmd at rate_hz; state: one cmd per fresh '
              'state; paired: one cmd per fresh state+nominal pair (lock-step)', True,
              choices=('timer', 'state', 'paired')),
    ParamSpec('rate_hz', 20.0, 'control rate of the timer trigger, and watchdog rate of the '
              'others', low=0.1, high=10000.0),
    ParamSpec('state_timeout', 0.5, 'seconds after the last good state before it counts as '
              'stale (stop command)', low=0.001, high=3600.0),
    ParamSpec('nominal_timeout', 0.5, 'seconds after the last good nominal command before it '
              'counts as stale (stop command)', low=0.001, high=3600.0),
    ParamSpec('enabled', True, 'false: pass the nominal command through always (~/enable)'),
    ParamSpec('learning', False, 'observe (state, action, next state) and update Omega and '
              'Psi online (~/learn)'),
    # The stabilizer's defaults are the core's (StabilizerConfig), so the two never disagree.
    ParamSpec('strategy', _CORE.strategy, 'recovery strategy', choices=STRATEGIES),
    ParamSpec('nudge_period', _CORE.nudge_period, 'nu: a nudge every nu-th control step of a '
              'recovery', low=1, high=1000),
    ParamSpec('exit_hysteresis', _CORE.exit_hysteresis, 'k: consecutive safe states before '
              'control is handed back', low=1, high=1000),
    ParamSpec('max_nudges', _CORE.max_nudges, 'abort a recovery (stop) after this many nudges; '
              '0: no limit', low=0, high=1000000),
    ParamSpec('block_after', _CORE.block_after, 'field strategy: no-change outcomes before an '
              'edge counts as blocked', low=1, high=1000),
    ParamSpec('target_tolerance', _CORE.target_tolerance, 'eps: eta may be up to (1 + eps) '
              'times farther than the nearest safe visited state (faster lookups in a large '
              'continuous Psi); 0: exact', low=0.0, high=100.0),
    ParamSpec('between_nudges', 'hold', 'what to publish on recovery steps between nudges: '
              'the hold command or the nominal', choices=('hold', 'nominal')),
    ParamSpec('actions', [], 'action names in index order; must match the model; empty: '
              "the model's", True, array_type='string'),
    ParamSpec('safe_low', [], "lower bounds of a safe box replacing the model's Z (e.g. the "
              "lander constraint -lambda <= x); empty: the model's Z", True, array_type='double'),
    ParamSpec('safe_high', [], 'upper bounds of that safe box (same length as safe_low)', True,
              array_type='double'),
    ParamSpec('state_type', 'float64_multi_array', 'state message type', True,
              choices=tuple(STATE_TYPES)),
    ParamSpec('state_fields', [], 'field paths read into the state vector (e.g. '
              'pose.pose.position.x, yaw); empty: the type default', True, array_type='string'),
    ParamSpec('state_frame_id', '', 'reject stamped states of another header.frame_id; '
              'empty: no check'),
    ParamSpec('state_cell_size', [], 'quantize the state to cells of this size (one value or '
              'one per dimension); empty: no quantization', True, array_type='double'),
    ParamSpec('state_origin', [], 'state value at the centre of cell 0 (one value or one per '
              'dimension); empty: 0', True, array_type='double'),
    ParamSpec('nominal_type', 'int32', 'nominal command message type', True,
              choices=tuple(COMMAND_TYPES)),
    ParamSpec('nominal_frame_id', '', 'reject TwistStamped nominals of another frame; empty: '
              'no check'),
    ParamSpec('twist_tolerance', 0.0, 'reject a nominal twist farther than this from every '
              'action; 0: accept any', True, 0.0, _BIG),
    ParamSpec('cmd_type', 'int32', 'output command message type', True,
              choices=tuple(COMMAND_TYPES)),
    ParamSpec('cmd_frame_id', '', 'header.frame_id of TwistStamped output', True),
    ParamSpec('executor', 'single_threaded', 'executor of main(): single_threaded (rclpy '
              'SingleThreadedExecutor) or events (rclpy.experimental.EventsExecutor, about '
              'ten times less overhead per callback)', True,
              choices=('single_threaded', 'events')),
    ParamSpec('diagnostics_period', 1.0, 'seconds between /diagnostics messages', low=0.05,
              high=3600.0),
    *_qos_specs(),
)
SPECS = {s.name: s for s in PARAMETERS}


@dataclass(frozen=True)
class QosParams:
    """Reliability and depth of one topic."""

    reliability: str
    depth: int


@dataclass(frozen=True)
class SupervisorParams:
    """All supervisor parameters (``commands.*`` excepted), as read from the node."""

    model_path: str
    save_path: str
    autostart: bool
    trigger: str
    rate_hz: float
    state_timeout: float
    nominal_timeout: float
    enabled: bool
    learning: bool
    strategy: str
    nudge_period: int
    exit_hysteresis: int
    max_nudges: int
    block_after: int
    target_tolerance: float
    between_nudges: str
    actions: tuple[str, ...]
    safe_low: tuple[float, ...]
    safe_high: tuple[float, ...]
    state_type: str
    state_fields: tuple[str, ...]
    state_frame_id: str
    state_cell_size: tuple[float, ...]
    state_origin: tuple[float, ...]
    nominal_type: str
    nominal_frame_id: str
    twist_tolerance: float
    cmd_type: str
    cmd_frame_id: str
    executor: str
    diagnostics_period: float
    qos: dict[str, QosParams]

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> SupervisorParams:
        """Build from a ``{parameter name: value}`` mapping holding every name of the schema."""
        kwargs: dict[str, Any] = {}
        for f in fields(cls):
            if f.name == 'qos':
                continue
            v = values[f.name]
            kwargs[f.name] = tuple(v) if isinstance(v, (list, tuple)) else v
        kwargs['qos'] = {t: QosParams(str(values[f'qos.{t}.reliability']),
                                      int(values[f'qos.{t}.depth'])) for t in QOS_TOPICS}
        return cls(**kwargs)

    def replace(self, changes: dict[str, Any]) -> SupervisorParams:
        """Return a copy with some (non-QoS) parameters changed."""
        values = {f.name: getattr(self, f.name) for f in fields(self) if f.name != 'qos'}
        for t, q in self.qos.items():
            values[f'qos.{t}.reliability'], values[f'qos.{t}.depth'] = q.reliability, q.depth
        values.update(changes)
        return SupervisorParams.from_values(values)


def descriptor(spec: ParamSpec) -> Any:
    """Return the rcl_interfaces ParameterDescriptor of a spec."""
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterType,
    )
    d = ParameterDescriptor(name=spec.name, description=spec.description,
                            read_only=spec.read_only)
    default = spec.default
    if isinstance(default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if spec.low is not None and spec.high is not None:
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                            step=1)]
    elif isinstance(default, float):
        d.type = ParameterType.PARAMETER_DOUBLE
        if spec.low is not None and spec.high is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                         to_value=float(spec.high), step=0.0)]
    elif isinstance(default, str):
        d.type = ParameterType.PARAMETER_STRING
        if spec.choices:
            d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif spec.array_type == 'string':
        d.type = ParameterType.PARAMETER_STRING_ARRAY
    elif spec.array_type == 'double':
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return d


def _declare_one(node: Any, spec: ParamSpec) -> Any:
    from rclpy.parameter import Parameter
    if not spec.array_type:
        return node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
    ptype = (Parameter.Type.STRING_ARRAY if spec.array_type == 'string'
             else Parameter.Type.DOUBLE_ARRAY)
    value = node.declare_parameter(spec.name, ptype, descriptor(spec)).value
    if value is None:
        # An empty list has no ROS type of its own: declare typed, then give it the typed [].
        node.set_parameters([Parameter(spec.name, ptype, list(spec.default))])
        value = list(spec.default)
    return value


def declare(node: Any) -> SupervisorParams:
    """Declare every schema parameter on ``node``; return their values (overrides applied).

    Raises:
        ConfigError: for an override that is not one of a parameter's choices. (rclpy itself
            raises for a wrong type or a value out of range.)

    """
    values = {spec.name: _declare_one(node, spec) for spec in PARAMETERS}
    for name, value in values.items():
        reason = check(name, value)
        if reason:
            raise ConfigError(reason)
    return SupervisorParams.from_values(values)


def check(name: str, value: Any) -> str:
    """Return why ``value`` is not acceptable for parameter ``name`` ('' when it is)."""
    spec = SPECS.get(name)
    if spec is None:
        return ''
    if spec.choices and value not in spec.choices:
        return f'{name} must be one of {list(spec.choices)}, got {value!r}'
    if spec.low is not None and spec.high is not None and not isinstance(value, bool):
        if isinstance(value, (int, float)) and not spec.low <= value <= spec.high:
            return f'{name} = {value} is out of range [{spec.low:g}, {spec.high:g}]'
    return ''


def check_all(changes: Iterable[tuple[str, Any]]) -> str:
    """Return the first reason a batch of changes is unacceptable ('' when all are fine)."""
    for name, value in changes:
        reason = check(name, value)
        if reason:
            return reason
    return ''


def command_names(actions: Sequence[str]) -> tuple[str, ...]:
    """Return the names of the configured commands: every action, then stop and hold."""
    return tuple(actions) + ('stop', 'hold')


def declare_commands(node: Any, actions: Sequence[str], cmd_type: str) -> dict[str, Any]:
    """Declare ``commands.<name>`` for each action and stop/hold; return name -> value.

    ``int32`` output: ``commands.<name>`` is the published integer (default: the action index;
    stop: -1; hold: the stop value). Twist output: ``commands.<name>.linear.x`` ... ``angular.z``
    (default 0; hold: the stop twist).

    Raises:
        ConfigError: for twist actions that coincide (the nominal could not be matched).

    """
    from rcl_interfaces.msg import ParameterDescriptor
    out: dict[str, Any] = {}
    for i, name in enumerate(command_names(actions)):
        role = 'the stop command' if name == 'stop' else (
            'the hold command (between nudges)' if name == 'hold' else f'action {name!r}')
        if cmd_type == 'int32':
            default = i if i < len(actions) else (-1 if name == 'stop' else out['stop'])
            pname = f'commands.{name}'
            if not node.has_parameter(pname):
                node.declare_parameter(pname, int(default), ParameterDescriptor(
                    description=f'Int32 value published for {role}', read_only=True))
            out[name] = int(node.get_parameter(pname).value)
            continue
        vec = np.zeros(6)
        for j, comp in enumerate(TWIST_FIELDS):
            pname = f'commands.{name}.{comp}'
            default = float(out['stop'][j]) if name == 'hold' else 0.0
            if not node.has_parameter(pname):
                node.declare_parameter(pname, default, ParameterDescriptor(
                    description=f'twist {comp} published for {role}', read_only=True))
            vec[j] = float(node.get_parameter(pname).value)
        if not np.all(np.isfinite(vec)):
            raise ConfigError(f'commands.{name} holds a non-finite value {vec.tolist()}')
        out[name] = vec
    if cmd_type != 'int32' and len(actions) > 1:
        mat = np.array([out[a] for a in actions])
        if len({tuple(r) for r in mat.tolist()}) != len(actions):
            raise ConfigError('two actions have the same twist command; set commands.<name>.'
                              'linear.x etc. so each action is distinct')
    return out
