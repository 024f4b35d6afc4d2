"""The supervisor's parameters: declared once with descriptors, gathered into one typed value.

``PARAMETERS`` is the schema (name, default, range or choices, description, read-only);
``from_declared`` types the values a node declared as a frozen :class:`SupervisorParams`;
``check`` validates a proposed runtime change (choices and ranges; rclpy also enforces
ranges, types and read-only from the descriptors). The per-action command values
(``commands.<name>``) depend on the action names and the output type, so the node declares
them when it builds its commands (:func:`selfstab_ros.ros.commands.command_lookup`).
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from selfstab_ros import paramspec
from selfstab_ros.core.dynamics import FITS
from selfstab_ros.core.dynamics_global import parse_bound
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.stabilizer import StabilizerConfig
from selfstab_ros.core.strategies import STRATEGIES
from selfstab_ros.core.strategies.plan import BETWEEN as PLAN_BETWEEN
from selfstab_ros.core.strategies.plan import NOMINAL_ROLLOUTS, PlannerConfig
from selfstab_ros.core.strategies.shield import FAULT_RESPONSES, ShieldConfig
from selfstab_ros.core.strategies.value import ValueConfig
from selfstab_ros.paramspec import ParamSpec, QosDefault, QosParams, qos_specs, read_qos
from selfstab_ros.supervisor.adapters import COMMAND_TYPES, STATE_TYPES, TWIST_FIELDS

_BIG = 1e9
_CORE = StabilizerConfig()
_PLAN = PlannerConfig()
_VALUE = ValueConfig()
_SHIELD = ShieldConfig()


def _plan_specs() -> list[ParamSpec]:
    # The planner's defaults are the core's (PlannerConfig); ``plan.neighbors`` is its k and
    # ``plan.radius`` 0 its unbounded radius (a ROS double range cannot hold inf).
    c = _PLAN
    return [
        ParamSpec('plan.horizon', c.horizon, 'plan strategy: planned decisions (every sequence '
                  'of that many actions is tried; actions**horizon <= 65536)', low=1, high=20),
        ParamSpec('plan.hold', c.hold, 'plan: control steps each planned action is held (set '
                  'it to nudge_period)', low=1, high=1000),
        ParamSpec('plan.neighbors', c.k, 'plan: k, recorded transitions per action in the local '
                  'fit', low=1, high=100000),
        ParamSpec('plan.radius', 0.0, 'plan: only neighbours within this normalised distance; '
                  '0: no limit', low=0.0, high=_BIG),
        ParamSpec('plan.min_neighbors', c.min_neighbors, 'plan: fewer neighbours (<= '
                  'plan.neighbors) and the action falls back to its global mean', low=1,
                  high=100000),
        ParamSpec('plan.ridge', c.ridge, 'plan: ridge of the local linear fit', low=0.0,
                  high=_BIG),
        ParamSpec('plan.fit', c.fit, 'plan: local model, linear (ridge fit) or mean',
                  choices=FITS),
        ParamSpec('plan.eps', c.eps, 'plan: approximate neighbour search tolerance; 0: exact',
                  low=0.0, high=100.0),
        ParamSpec('plan.trim', c.trim, 'plan: drop neighbours whose change is more than this '
                  'many robust standard deviations off; 0: keep all', low=0.0, high=100.0),
        ParamSpec('plan.path_weight', c.path_weight, 'plan: weight of the mean predicted d_Z '
                  'along a sequence (> 0 prefers getting back sooner)', low=0.0, high=_BIG),
        ParamSpec('plan.illegitimate_penalty', c.illegitimate_penalty, 'plan: cost of a '
                  'predicted state outside L', low=0.0, high=_BIG),
        ParamSpec('plan.between', c.between, 'plan: what the model predicts between nudges: '
                  'hold (the nudge held) or behaviour (what the recorded transitions did)',
                  choices=PLAN_BETWEEN),
        ParamSpec('plan.tail', c.tail, 'plan: steps of behaviour after the horizon before d_Z '
                  'is read', low=0, high=1000),
        ParamSpec('plan.nominal_margin', -1.0, 'plan: keep the nominal (no override) when it is '
                  'predicted to cost at most this more than the best plan; < 0: off',
                  low=-1.0, high=_BIG),
        ParamSpec('plan.nominal_rollout', c.nominal_rollout, 'plan: how the kept nominal is '
                  'predicted: plan (then the best sequence), behaviour (then the recorded '
                  'behaviour) or policy (then a learned model of the nominal policy)',
                  choices=NOMINAL_ROLLOUTS),
        ParamSpec('plan.nominal_progress', c.nominal_progress, 'plan: keep the nominal only '
                  'while its rollout is predicted to end closer to Z than the state is now'),
        ParamSpec('plan.policy_k', c.policy_k, 'plan, nominal_rollout policy: nearest recorded '
                  '(state, nominal action) pairs whose majority predicts the nominal', low=1,
                  high=1000),
        ParamSpec('plan.policy_capacity', c.policy_capacity, 'plan, nominal_rollout policy: the '
                  'most recent (state, nominal action) pairs kept', low=1, high=10_000_000),
        ParamSpec('plan.policy_rebuild', c.policy_rebuild, 'plan, nominal_rollout policy: '
                  'pairs added between two rebuilds of its KD-tree', low=1, high=10_000_000),
        ParamSpec('plan.refit_depth', c.refit_depth, 'plan: refit the local model around the '
                  'predicted states of this many blocks (< horizon)', low=0, high=19),
        ParamSpec('plan.rebuild_growth', c.rebuild_growth, 'plan: rebuild the local model when '
                  'the transition store grew by this factor', low=1.0, high=1000.0),
        ParamSpec('plan.safety', [], "plan: extra per-attribute costs 'attribute:low:high:"
                  "weight' (attribute by name or index, bounds may be inf), e.g. "
                  "'angle:-0.4:0.4:5'", array_type='string'),
    ]


def _value_specs() -> list[ParamSpec]:
    # The value strategy's defaults are the core's (ValueConfig).
    c = _VALUE
    return [
        ParamSpec('value.hold', c.hold, 'value strategy: control steps each action is held in '
                  'the value iteration (its macro step)', True, 1, 1000),
        ParamSpec('value.lookahead', c.lookahead, 'value: control steps each action is rolled '
                  'out at a decision before V is read; 0: value.hold', True, 0, 1000),
        ParamSpec('value.grid', [], "value: the grid along an attribute, 'name:cells' or "
                  "'name:low:high:cells' (by name or index); others: 25 nodes across L, 24 "
                  "around an angle, 3 across the recorded range, e.g. 'w:-1.0:1.0:3'", True,
                  array_type='string'),
    ]


def _shield_specs() -> list[ParamSpec]:
    # The shield's defaults are the core's (ShieldConfig); its other settings are fixed there.
    c = _SHIELD
    return [
        ParamSpec('shield.horizon', c.horizon, 'shield strategy: control steps each backup is '
                  'rolled out on the learned model', low=10, high=1000),
        ParamSpec('shield.samples', c.samples, 'shield: library backups rolled out per '
                  'decision besides the plain learned LQRs', low=0, high=1000),
        ParamSpec('shield.depends_on', [], 'shield: the attributes the learned global model '
                  'depends on, when the model spec declares no dynamics:; empty: every one',
                  array_type='string'),
        ParamSpec('shield.angles', [], 'shield: which of those are angles (features cos, sin)',
                  array_type='string'),
        ParamSpec('shield.serves', [], "shield: 'attribute:low:high' bounds where the global "
                  "model applies (e.g. 'leg1:-inf:0.5': not on the ground); empty: everywhere",
                  array_type='string'),
        ParamSpec('shield.faults', c.faults, 'shield: notice actions whose observed effect no '
                  'longer matches the learned one, and stop playing them'),
        ParamSpec('shield.fault_response', c.fault_response, 'shield: while an action is '
                  'broken, replan without it or keep the nominal (hands_off)',
                  choices=FAULT_RESPONSES),
        ParamSpec('shield.keep_nominal', c.keep_nominal, 'shield: learn the nominal from its '
                  'recorded actions and keep it wherever that learned nominal is predicted to '
                  'reach Z (minimal intervention)'),
    ]


#: ``metric`` values: ``model`` keeps the model file's p-norm, the others are Metric.named's.
METRIC_CHOICES = ('model', 'manhattan', 'euclidean', 'chebyshev')

#: The supervisor's topics with configurable QoS (``qos.<topic>.*``), all reliable, depth 10.
QOS_TOPICS = ('state', 'nominal', 'cmd', 'events', 'diagnostics')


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
    *_plan_specs(),
    *_value_specs(),
    *_shield_specs(),
    ParamSpec('between_nudges', 'hold', 'what to publish on recovery steps between nudges: '
              'the hold command or the nominal', choices=('hold', 'nominal')),
    ParamSpec('actions', [], 'action names in index order; must match the model; empty: '
              "the model's", True, array_type='string'),
    ParamSpec('safe_low', [], "lower bounds of a safe box replacing the model's Z (e.g. the "
              "lander constraint -lambda <= x); empty: the model's Z", True, array_type='double'),
    ParamSpec('safe_high', [], 'upper bounds of that safe box (same length as safe_low)', True,
              array_type='double'),
    ParamSpec('metric', 'model', "distance of d_Z and of greedy's nearest safe target: model "
              "(the model file's) or manhattan, euclidean, chebyshev", True,
              choices=METRIC_CHOICES),
    ParamSpec('metric_weights', [], 'per-attribute weights of that distance, one per state '
              'value, finite, >= 0, not all 0 (the lander: x only, [1, 0, 0, 0, 0, 0, 0, 0]); '
              "empty: the model's", True, array_type='double'),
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
    ParamSpec('max_stamp_ahead', 1.0, 'reject a stamped state or nominal whose header stamp is '
              'more than this many seconds ahead of the node clock', low=0.001, high=3600.0),
    ParamSpec('stamp_jump', 1.0, 'a stamp this many seconds older than the last accepted one '
              '(or the node clock going back as much) is a clock jump: re-anchor with a WARN; '
              'smaller steps back are rejected as out of order', low=0.001, high=3600.0),
    ParamSpec('max_linear', 0.0, "limit on the norm of a nominal twist's linear part; 0: 1.5 "
              "times the largest configured command's", True, 0.0, _BIG),
    ParamSpec('max_angular', 0.0, "limit on the norm of a nominal twist's angular part; 0: "
              "1.5 times the largest configured command's", True, 0.0, _BIG),
    ParamSpec('twist_limits', 'reject', 'a nominal twist beyond max_linear/max_angular: reject '
              '(stop command) or clamp (scaled down to the limit)', True,
              choices=('reject', 'clamp')),
    ParamSpec('twist_tolerance', 0.0, 'reject a nominal twist farther than this from every '
              'action; 0: accept any', True, 0.0, _BIG),
    ParamSpec('cmd_type', 'int32', 'output command message type', True,
              choices=tuple(COMMAND_TYPES)),
    ParamSpec('cmd_frame_id', '', 'header.frame_id of TwistStamped output', True),
    ParamSpec('executor', 'single_threaded', 'executor of main(): single_threaded (rclpy '
              'SingleThreadedExecutor) or events (rclpy.experimental.EventsExecutor, about '
              'ten times less overhead per callback)', True,
              choices=('single_threaded', 'events')),
    # 'disabled', not 'off': YAML and rcl read a bare off as the boolean false
    ParamSpec('fast_path', 'auto', 'auto: read the state and nominal as raw CDR bytes and '
              'publish the cmd pre-serialized, for the types that allow it (state '
              'float64_multi_array, nominal and cmd int32 or twist), the message path for the '
              'others; disabled: the message path always', True,
              choices=('auto', 'disabled')),
    ParamSpec('diagnostics_period', 1.0, 'seconds between /diagnostics messages', low=0.05,
              high=3600.0),
    *qos_specs({t: QosDefault() for t in QOS_TOPICS}, max_depth=10000),
)
SPECS = {s.name: s for s in PARAMETERS}
PLAN_PARAMS = tuple(s.name for s in PARAMETERS if s.name.startswith('plan.'))
VALUE_PARAMS = tuple(s.name for s in PARAMETERS if s.name.startswith('value.'))
SHIELD_PARAMS = tuple(s.name for s in PARAMETERS if s.name.startswith('shield.'))


@dataclass(frozen=True)
class PlanParams:
    """The ``plan.*`` parameters (see :func:`selfstab_ros.supervisor.prepare.planner_config`)."""

    horizon: int
    hold: int
    neighbors: int
    radius: float
    min_neighbors: int
    ridge: float
    fit: str
    eps: float
    trim: float
    path_weight: float
    illegitimate_penalty: float
    between: str
    tail: int
    rebuild_growth: float
    safety: tuple[str, ...]
    nominal_margin: float = -1.0
    nominal_rollout: str = 'plan'
    refit_depth: int = 0
    policy_k: int = 5
    policy_capacity: int = 20_000
    policy_rebuild: int = 1000
    nominal_progress: bool = False


@dataclass(frozen=True)
class ValueParams:
    """The ``value.*`` parameters (see :func:`selfstab_ros.supervisor.prepare.value_config`)."""

    hold: int
    lookahead: int
    grid: tuple[str, ...]


@dataclass(frozen=True)
class ShieldParams:
    """The ``shield.*`` parameters (see :func:`selfstab_ros.supervisor.prepare.shield_config`)."""

    horizon: int
    samples: int
    depends_on: tuple[str, ...]
    angles: tuple[str, ...]
    serves: tuple[str, ...]
    faults: bool
    fault_response: str
    keep_nominal: bool


def parse_safety_term(text: Any) -> tuple[str, float, float, float]:
    """Return ``(attribute, low, high, weight)`` of a ``plan.safety`` entry.

    The attribute stays as written (a name or an index: the model resolves it).

    Raises:
        ConfigError: for an entry that is not ``attribute:low:high:weight`` with numbers,
            low <= high and a finite weight >= 0.

    """
    parts = text.split(':') if isinstance(text, str) else []
    try:
        if len(parts) != 4 or not parts[0].strip():
            raise ValueError
        low, high, weight = (float(v) for v in parts[1:])
    except ValueError:
        raise ConfigError(f'plan.safety entry {text!r} is not attribute:low:high:weight '
                          "(e.g. 'angle:-0.4:0.4:5')") from None
    if not low <= high:
        raise ConfigError(f'plan.safety entry {text!r} needs low <= high')
    if not (weight >= 0 and math.isfinite(weight)):
        raise ConfigError(f'plan.safety entry {text!r} needs a finite weight >= 0')
    return parts[0].strip(), low, high, weight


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
    metric: str
    metric_weights: tuple[float, ...]
    state_type: str
    state_fields: tuple[str, ...]
    state_frame_id: str
    state_cell_size: tuple[float, ...]
    state_origin: tuple[float, ...]
    nominal_type: str
    nominal_frame_id: str
    max_stamp_ahead: float
    stamp_jump: float
    max_linear: float
    max_angular: float
    twist_limits: str
    twist_tolerance: float
    cmd_type: str
    cmd_frame_id: str
    executor: str
    fast_path: str
    diagnostics_period: float
    qos: dict[str, QosParams]
    plan: PlanParams
    value: ValueParams
    shield: ShieldParams

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> SupervisorParams:
        """Build from a ``{parameter name: value}`` mapping holding every name of the schema."""
        kwargs: dict[str, Any] = {}
        for f in fields(cls):
            if f.name in _GROUPS:
                continue
            v = values[f.name]
            kwargs[f.name] = tuple(v) if isinstance(v, (list, tuple)) else v
        kwargs['qos'] = read_qos(values, QOS_TOPICS)
        plan = {n[len('plan.'):]: values[n] for n in PLAN_PARAMS}
        plan['safety'] = tuple(plan['safety'])
        kwargs['plan'] = PlanParams(**plan)
        value = {n[len('value.'):]: values[n] for n in VALUE_PARAMS}
        kwargs['value'] = ValueParams(value['hold'], value['lookahead'], tuple(value['grid']))
        shield = {n[len('shield.'):]: values[n] for n in SHIELD_PARAMS}
        kwargs['shield'] = ShieldParams(**{k: tuple(v) if isinstance(v, (list, tuple)) else v
                                           for k, v in shield.items()})
        return cls(**kwargs)

    def replace(self, changes: dict[str, Any]) -> SupervisorParams:
        """Return a copy with some (non-QoS) parameters changed."""
        values = {f.name: getattr(self, f.name) for f in fields(self)
                  if f.name not in _GROUPS}
        for t, q in self.qos.items():
            values[f'qos.{t}.reliability'], values[f'qos.{t}.depth'] = q.reliability, q.depth
            values[f'qos.{t}.durability'] = q.durability
        for n in PLAN_PARAMS:
            values[n] = getattr(self.plan, n[len('plan.'):])
        for n in VALUE_PARAMS:
            values[n] = getattr(self.value, n[len('value.'):])
        for n in SHIELD_PARAMS:
            values[n] = getattr(self.shield, n[len('shield.'):])
        values.update(changes)
        return SupervisorParams.from_values(values)


#: the fields of SupervisorParams that group several parameters
_GROUPS = ('qos', 'plan', 'value', 'shield')


def from_declared(values: dict[str, Any]) -> SupervisorParams:
    """Return the typed parameters of the values a node declared (overrides applied).

    Raises:
        ConfigError: for what the descriptors cannot express: a malformed ``plan.safety``
            entry, bad ``metric_weights``.

    """
    reason = extra_checks(values)
    if reason:
        raise ConfigError(reason)
    return SupervisorParams.from_values(values)


def check_metric_weights(weights: Any) -> str:
    """Return why ``weights`` are not acceptable ``metric_weights`` ('' when they are).

    Empty is fine (the model's weights); otherwise every weight is finite and >= 0 and one is
    > 0. Whether there is one per state value only the model says (:func:`prepare.model_metric`).
    """
    try:
        w = np.asarray(list(weights), dtype=np.float64)
    except (TypeError, ValueError):
        return f'metric_weights must be numbers, got {weights!r}'
    if w.size == 0:
        return ''
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        return (f'metric_weights must be finite and >= 0 with one > 0, got '
                f'{[float(x) for x in w.ravel()]}')
    return ''


def extra_checks(values: dict[str, Any]) -> str:
    """The checks the descriptors cannot express: ``plan.safety``, ``shield.serves``, weights."""
    return (_check_safety(values.get('plan.safety', []))
            or _check_bounds(values.get('shield.serves', []))
            or check_metric_weights(values.get('metric_weights', [])))


def _check_bounds(entries: Any) -> str:
    try:
        for entry in entries:
            parse_bound(entry)
    except ConfigError as exc:
        return f'shield.serves: {exc}'
    return ''


def _check_safety(entries: Any) -> str:
    try:
        for entry in entries:
            parse_safety_term(entry)
    except ConfigError as exc:
        return str(exc)
    return ''


def check(name: str, value: Any) -> str:
    """Return why ``value`` is not acceptable for parameter ``name`` ('' when it is)."""
    if name == 'plan.safety':
        return _check_safety(value)
    if name == 'shield.serves':
        return _check_bounds(value)
    if name == 'metric_weights':
        return check_metric_weights(value)
    return paramspec.check(SPECS, name, value)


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


def resolve_commands(lookup: Callable[[str, Any, str], Any], actions: Sequence[str],
                     cmd_type: str) -> dict[str, Any]:
    """Return name -> command value for each action and stop/hold; the node and offline share it.

    ``lookup(parameter name, default, description)`` returns the parameter's value (the node
    declares it; a parameter file gives it or the default). ``int32`` output: ``commands.<name>``
    is the published integer (default: the action index; stop: -1; hold: the stop value).
    Twist output: ``commands.<name>.linear.x`` ... ``angular.z`` (default 0; hold: the stop
    twist).

    Raises:
        ConfigError: for a non-numeric or non-finite value, or twist actions that coincide (the
            nominal could not be matched).

    """
    out: dict[str, Any] = {}
    for i, name in enumerate(command_names(actions)):
        role = 'the stop command' if name == 'stop' else (
            'the hold command (between nudges)' if name == 'hold' else f'action {name!r}')
        if cmd_type == 'int32':
            default = i if i < len(actions) else (-1 if name == 'stop' else out['stop'])
            pname = f'commands.{name}'
            value = lookup(pname, int(default), f'Int32 value published for {role}')
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ConfigError(f'{pname} must be an integer, got {value!r}')
            out[name] = int(value)
            continue
        vec = np.zeros(6)
        for j, comp in enumerate(TWIST_FIELDS):
            pname = f'commands.{name}.{comp}'
            default = float(out['stop'][j]) if name == 'hold' else 0.0
            value = lookup(pname, default, f'twist {comp} published for {role}')
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ConfigError(f'{pname} must be a number, got {value!r}')
            vec[j] = float(value)
        if not np.all(np.isfinite(vec)):
            raise ConfigError(f'commands.{name} holds a non-finite value {vec.tolist()}')
        out[name] = vec
    if cmd_type != 'int32' and len(actions) > 1:
        mat = np.array([out[a] for a in actions])
        if len({tuple(r) for r in mat.tolist()}) != len(actions):
            raise ConfigError('two actions have the same twist command; set commands.<name>.'
                              'linear.x etc. so each action is distinct')
    return out


def read_params_file(path: str | os.PathLike[str],
                     node_name: str = 'supervisor') -> dict[str, Any]:
    """Return the flat ``{name: value}`` a ROS ``--params-file`` gives a node, without ROS.

    The file is read as rcl reads it (:func:`selfstab_ros.paramsfile.read_params`): the
    ``/**`` section and every section naming ``node_name`` apply in file order, nested keys
    are joined with dots (``commands: {N: 0}`` -> ``commands.N``), every value is typed as rcl
    types it and checked against the supervisor's parameter kinds.

    Raises:
        ConfigError: the file cannot be read, is not a parameter file or holds a value the
            node would refuse (one line naming the file and the key).

    """
    from selfstab_ros.paramsfile import read_params
    return read_params(path, node_name, kinds())


def kinds() -> dict[str, str]:
    """Return every schema parameter's kind (``bool``, ``double``, ``string_array``, ...)."""
    return {spec.name: spec.type for spec in PARAMETERS}


def params_from_values(flat: dict[str, Any], source: str = 'parameters') -> SupervisorParams:
    """Return the :class:`SupervisorParams` of flat values (missing names: their defaults).

    Raises:
        ConfigError: for a value of the wrong type, out of range or not one of the choices.

    """
    values = paramspec.values_from_flat(PARAMETERS, flat, source)
    reason = extra_checks(values)
    if reason:
        raise ConfigError(f'{source}: {reason}')
    return SupervisorParams.from_values(values)


def load_params_file(path: str | os.PathLike[str], node_name: str = 'supervisor'
                     ) -> tuple[SupervisorParams, dict[str, Any]]:
    """Return the parameters and the flat values (``commands.*`` too) of a parameter file."""
    flat = read_params_file(path, node_name)
    return params_from_values(flat, str(path)), flat


def file_commands(flat: dict[str, Any], actions: Sequence[str], cmd_type: str) -> dict[str, Any]:
    """Return the command values a parameter file's flat values give (see resolve_commands)."""
    return resolve_commands(lambda name, default, _: flat.get(name, default), actions, cmd_type)
