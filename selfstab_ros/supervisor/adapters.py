"""Message -> vector adapters of the supervisor: ROS messages in, plain numbers out.

State adapters turn a state message (``Float64MultiArray``, ``Odometry``, ``PoseStamped``,
``Pose2D``, read through field paths) into the model's state vector, optionally quantized to
grid cells. Nominal adapters turn the policy's command (``Int32`` action index,
``Twist``/``TwistStamped`` matched to the nearest configured action) into an action index.
They read any object with the message's attributes: an rclpy message in the node, a message
decoded from a log's schema offline. No ROS message package is imported here: the field paths
are checked against the table of each type's numeric fields (``STATE_TYPES``, held to the
message definitions by a test), and the output messages are built in the ROS shell
(:mod:`selfstab_ros.ros.commands`).

The fast path: for the fixed-layout types (``fast_path_support``), ``convert_raw`` reads the
serialized CDR bytes of a raw subscription (:mod:`selfstab_ros.supervisor.cdr`) with the same
checks and the same error texts as ``convert``.

Every ``convert`` turns a malformed message (a wrong length, NaN or infinity, a field it lacks
or cannot read as a number, an unknown action, a twist beyond the limits) into
:class:`AdapterError` (an ``InvalidInputError``) naming what was wrong; building an adapter or
an encoder from bad parameters is a ``ConfigError``. Nothing here logs or touches a node, so the
functions are tested without spinning anything.
"""
from __future__ import annotations

import array
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from operator import attrgetter
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.supervisor import cdr

FloatArray = NDArray[np.float64]



@dataclass(frozen=True)
class StateType:
    """A ``state_type`` parameter value: its message and the fields a state may read.

    Attributes:
        message: the ROS type name (``nav_msgs/msg/Odometry``).
        default_fields: the fields read when ``state_fields`` is empty (None: the array data).
        numbers: every numeric (scalar) field path of the message.
        orientation: the quaternion a bare ``yaw`` field reads (None: the type has none).

    """

    message: str
    default_fields: tuple[str, ...] | None
    numbers: frozenset[str] = frozenset()
    orientation: str | None = None

    def quaternions(self) -> frozenset[str]:
        """The paths of the message's quaternions (a field ``<path>.yaw`` reads their yaw)."""
        return frozenset(p[:-2] for p in self.numbers if p.endswith('.w'))


def _fields(prefix: str, names: str) -> frozenset[str]:
    return frozenset(f'{prefix}{n}' for n in names.split())


_HEADER = _fields('header.stamp.', 'sec nanosec')
_POSE = ('position.x position.y position.z orientation.x orientation.y orientation.z '
         'orientation.w')
#: state types by parameter value
STATE_TYPES: dict[str, StateType] = {
    'float64_multi_array': StateType('std_msgs/msg/Float64MultiArray', None),
    'odometry': StateType(
        'nav_msgs/msg/Odometry', ('pose.pose.position.x', 'pose.pose.position.y', 'yaw'),
        _HEADER | _fields('pose.pose.', _POSE)
        | _fields('twist.twist.', 'linear.x linear.y linear.z angular.x angular.y angular.z'),
        'pose.pose.orientation'),
    'pose_stamped': StateType(
        'geometry_msgs/msg/PoseStamped', ('pose.position.x', 'pose.position.y', 'yaw'),
        _HEADER | _fields('pose.', _POSE), 'pose.orientation'),
    'pose2d': StateType('geometry_msgs/msg/Pose2D', ('x', 'y', 'theta'), _fields('', 'x y theta')),
}
#: the state types whose messages carry a header stamp
STAMPED_STATE_TYPES = frozenset(k for k, v in STATE_TYPES.items()
                                if 'header.stamp.sec' in v.numbers)
#: command types (nominal input and cmd output) by parameter value: the ROS type names
COMMAND_TYPES: dict[str, str] = {
    'int32': 'std_msgs/msg/Int32',
    'twist': 'geometry_msgs/msg/Twist',
    'twist_stamped': 'geometry_msgs/msg/TwistStamped',
}
#: the six twist components, in the order of a twist vector
TWIST_FIELDS = ('linear.x', 'linear.y', 'linear.z', 'angular.x', 'angular.y', 'angular.z')


class AdapterError(InvalidInputError):
    """A message could not be turned into a valid state or command; the text says why."""


#: the types the fast path reads raw (state, nominal) and publishes pre-serialized (cmd)
RAW_STATE_TYPES = ('float64_multi_array',)
RAW_COMMAND_TYPES = ('int32', 'twist')


def fast_path_support(state_type: str, nominal_type: str,
                      cmd_type: str) -> tuple[bool, bool, bool]:
    """Return whether the state, the nominal and the cmd of these types can go raw."""
    return (state_type in RAW_STATE_TYPES, nominal_type in RAW_COMMAND_TYPES,
            cmd_type in RAW_COMMAND_TYPES)


#: what reading a message that is not what its type promises raises (a duck-typed or hostile
#: object, a field path the instance lacks, a non-numeric value); ``convert`` says AdapterError.
_UNREADABLE = (AttributeError, TypeError, ValueError, OverflowError, IndexError)


def find_state_type(name: str) -> StateType:
    """Return the :class:`StateType` of a ``state_type`` parameter value.

    Raises:
        ConfigError: for an unknown value.

    """
    try:
        return STATE_TYPES[name]
    except KeyError:
        raise ConfigError(
            f'unknown state_type {name!r}; choose one of {sorted(STATE_TYPES)}') from None


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rotation about z, radians in [-pi, pi]) of a quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def stamp_ns(msg: Any) -> int | None:
    """Return the header stamp of a stamped message in nanoseconds, None without a header."""
    header = getattr(msg, 'header', None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class StateAdapter(Protocol):
    """Turns a state message into the model's state vector."""

    dim: int

    def convert(self, msg: Any) -> FloatArray:
        """Return the state vector of ``msg``; raise AdapterError when malformed."""
        ...


@dataclass(frozen=True)
class Quantizer:
    """Map continuous values to grid cells: ``cell = floor((x - origin) / size + 0.5)``."""

    cell_size: tuple[float, ...]
    origin: tuple[float, ...]

    @classmethod
    def build(cls, cell_size: Sequence[float], origin: Sequence[float],
              dim: int) -> Quantizer | None:
        """Return a quantizer for ``dim`` values, or None when ``cell_size`` is empty.

        A single cell size or origin applies to every dimension.

        Raises:
            ConfigError: for lengths that fit neither 1 nor ``dim``, or sizes that are not > 0.

        """
        if len(cell_size) == 0:
            return None
        size = _broadcast('state_cell_size', cell_size, dim)
        org = _broadcast('state_origin', origin or (0.0,), dim)
        if not all(math.isfinite(s) and s > 0 for s in size):
            raise ConfigError(f'state_cell_size must be finite and > 0, got {list(cell_size)}')
        if not all(math.isfinite(o) for o in org):
            raise ConfigError(f'state_origin must be finite, got {list(origin)}')
        return cls(size, org)

    def __call__(self, values: FloatArray) -> FloatArray:
        """Return the cell of each value."""
        cells: FloatArray = np.floor((values - np.asarray(self.origin))
                                     / np.asarray(self.cell_size) + 0.5)
        return cells


def _broadcast(name: str, values: Sequence[float], dim: int) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) == 1:
        return vals * dim
    if len(vals) != dim:
        raise ConfigError(f'{name} has {len(vals)} values; the state has {dim}')
    return vals


def _finite_state(values: FloatArray, dim: int, what: str) -> FloatArray:
    if values.shape[0] != dim:
        raise AdapterError(f'{what} has {values.shape[0]} values, expected {dim}')
    if not np.all(np.isfinite(values)):
        raise AdapterError(f'{what} {values.tolist()} holds a NaN or infinite value')
    return values


class ArrayStateAdapter:
    """``std_msgs/Float64MultiArray``: the data is the state vector (optionally quantized)."""

    def __init__(self, dim: int, quantizer: Quantizer | None = None) -> None:
        """Expect states of ``dim`` values."""
        if dim <= 0:
            raise ConfigError(f'state dimension must be positive, got {dim}')
        self.dim = dim
        self.quantizer = quantizer

    def convert(self, msg: Any) -> FloatArray:
        """Return the data as a float vector; AdapterError if malformed (length, NaN, type)."""
        try:
            data = msg.data
            if len(data) != self.dim:
                raise AdapterError(f'state has {len(data)} values, expected {self.dim}')
            # The hot path: a sum of finite values is finite unless it overflows; only then, or
            # for a NaN/inf, look closer. Cheaper than numpy's isfinite on a few values.
            total = sum(data)
            if total - total != 0.0:
                _finite_state(np.array(data, dtype=np.float64), self.dim, 'state')
            if isinstance(data, array.array) and data.typecode == 'd':
                values: FloatArray = np.frombuffer(data, dtype=np.float64).copy()
            else:
                values = np.array(data, dtype=np.float64)
        except _UNREADABLE as exc:
            raise AdapterError(f'state data unreadable: {exc}') from None
        return values if self.quantizer is None else self.quantizer(values)

    def convert_raw(self, buf: bytes) -> FloatArray:
        """Return the state of a serialized message; AdapterError as ``convert`` (and bad CDR)."""
        try:  # the checks and texts of convert, which wraps its own errors the same way
            values = cdr.read_float64_array(buf)
            if values.shape[0] != self.dim:
                raise AdapterError(f'state has {values.shape[0]} values, expected {self.dim}')
            total = sum(values.tolist())
            if total - total != 0.0:
                _finite_state(values, self.dim, 'state')
        except _UNREADABLE as exc:
            raise AdapterError(f'state data unreadable: {exc}') from None
        return values if self.quantizer is None else self.quantizer(values)


def _getter(path: str, orientation: str | None) -> Callable[[Any], float]:
    """Compile a field path to a function; a path ending in ``yaw`` reads a quaternion's yaw."""
    parts = path.split('.')
    if not path or any(not p.isidentifier() for p in parts):
        raise ConfigError(f'state field {path!r} is not a dotted field path')
    if parts[-1] != 'yaw':
        get = attrgetter(path)
        return lambda msg: float(get(msg))
    if len(parts) == 1:
        if orientation is None:
            raise ConfigError('state field "yaw" needs a path to a quaternion for this type, '
                              'e.g. "pose.orientation.yaw"')
        quaternion = attrgetter(orientation)
    else:
        quaternion = attrgetter('.'.join(parts[:-1]))

    def yaw(msg: Any) -> float:
        q = quaternion(msg)
        return yaw_from_quaternion(q.x, q.y, q.z, q.w)
    return yaw


class FieldStateAdapter:
    """The state read through dotted field paths (``pose.pose.position.x``).

    A path ending in ``yaw`` reads the yaw of the quaternion at its parent path; a bare ``yaw``
    uses the orientation of the state type (``odometry``, ``pose_stamped``).
    """

    def __init__(self, fields: Sequence[str], *, orientation: str | None = None,
                 quantizer: Quantizer | None = None, kind: StateType | None = None) -> None:
        """Compile the field paths; check them against ``kind``'s numeric fields if given.

        Raises:
            ConfigError: for an empty field list or a path the message type does not have.

        """
        if len(fields) == 0:
            raise ConfigError('state_fields is empty')
        self.fields = tuple(fields)
        self.dim = len(self.fields)
        self.quantizer = quantizer
        self._getters = tuple(_getter(f, orientation) for f in self.fields)
        if kind is not None:
            known = kind.numbers | {f'{q}.yaw' for q in kind.quaternions()} | (
                {'yaw'} if orientation else set())
            for path in self.fields:
                if path not in known:
                    raise ConfigError(f'state field {path!r} is not a numeric field of '
                                      f'{kind.message}')

    def convert(self, msg: Any) -> FloatArray:
        """Return the state read through the field paths; AdapterError if malformed."""
        try:
            values = np.fromiter((get(msg) for get in self._getters), dtype=np.float64,
                                 count=self.dim)
        except _UNREADABLE as exc:
            raise AdapterError(f'state fields {list(self.fields)} unreadable: {exc}') from None
        values = _finite_state(values, self.dim, 'state')
        return values if self.quantizer is None else self.quantizer(values)


def make_state_adapter(state_type: str, dim: int, fields: Sequence[str] = (),
                       quantizer: Quantizer | None = None) -> StateAdapter:
    """Build the state adapter for a ``state_type`` parameter and the model dimension ``dim``.

    Raises:
        ConfigError: for an unknown type, bad field paths, or fields that do not give ``dim``
            values.

    """
    kind = find_state_type(state_type)
    if state_type == 'float64_multi_array' and not fields:
        return ArrayStateAdapter(dim, quantizer)
    if state_type == 'float64_multi_array':
        raise ConfigError('state_fields are not used with float64_multi_array (its data is '
                          'the state); leave them empty')
    chosen = tuple(fields) or kind.default_fields or ()
    adapter = FieldStateAdapter(chosen, orientation=kind.orientation, quantizer=quantizer,
                                kind=kind)
    if adapter.dim != dim:
        raise ConfigError(f'state_fields give {adapter.dim} values {list(chosen)}, but the '
                          f'model state has {dim}')
    return adapter


def twist_vector(spec: Mapping[str, float]) -> FloatArray:
    """Return a 6-vector from ``{'linear.x': 0.5, ...}`` (missing components are 0).

    Raises:
        ConfigError: for an unknown component or a non-finite value.

    """
    out = np.zeros(6, dtype=np.float64)
    for key, value in spec.items():
        if key not in TWIST_FIELDS:
            raise ConfigError(f'unknown twist component {key!r}; use {list(TWIST_FIELDS)}')
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f'twist component {key} = {value!r} is not finite')
        out[TWIST_FIELDS.index(key)] = v
    return out


def read_twist(twist: Any) -> FloatArray:
    """Return the 6-vector (linear xyz, angular xyz) of a ``geometry_msgs/Twist``."""
    lin, ang = twist.linear, twist.angular
    return np.array((lin.x, lin.y, lin.z, ang.x, ang.y, ang.z), dtype=np.float64)


class NominalAdapter(Protocol):
    """Turns the policy's command message into an action index."""

    def convert(self, msg: Any) -> int:
        """Return the action index; raise AdapterError when malformed or unknown."""
        ...


class IndexNominalAdapter:
    """``std_msgs/Int32``: the value is the action index."""

    def __init__(self, n_actions: int) -> None:
        """Accept indices ``0 .. n_actions - 1``."""
        self.n_actions = n_actions

    def convert(self, msg: Any) -> int:
        """Return the index; AdapterError for an unknown one or data that are no integer."""
        try:
            index = int(msg.data)
        except _UNREADABLE as exc:
            raise AdapterError(f'nominal action index unreadable: {exc}') from None
        return self._check(index)

    def convert_raw(self, buf: bytes) -> int:
        """Return the index of a serialized ``Int32``; AdapterError as ``convert``."""
        try:
            index = cdr.read_int32(buf)
        except cdr.CdrError as exc:
            raise AdapterError(f'nominal action index unreadable: {exc}') from None
        return self._check(index)

    def _check(self, index: int) -> int:
        if not 0 <= index < self.n_actions:
            raise AdapterError(f'unknown action index {index}; valid 0..{self.n_actions - 1}')
        return index


class TwistNominalAdapter:
    """``Twist``/``TwistStamped``: the nearest configured action (Euclidean in the 6-vector).

    Args:
        actions: (n_actions, 6) twist of each action.
        tolerance: reject a twist farther than this from every action (0: accept any).
        stamped: read ``msg.twist`` (TwistStamped) instead of ``msg``.
        max_linear, max_angular: limits on the norms of the linear and angular parts; a twist
            beyond them is rejected, or with ``clamp`` scaled down onto them (per part).
            ``inf`` means no limit.

    After ``convert``, ``last_vector`` is the accepted (possibly clamped) twist and
    ``last_exact`` the index of the action whose twist it equals (None: no action's).
    """

    def __init__(self, actions: FloatArray, tolerance: float = 0.0,
                 stamped: bool = False, *, max_linear: float = math.inf,
                 max_angular: float = math.inf, clamp: bool = False) -> None:
        """Keep the action twists and the limits."""
        self.actions = np.asarray(actions, dtype=np.float64)
        if self.actions.ndim != 2 or self.actions.shape[1] != 6 or self.actions.shape[0] == 0:
            raise ConfigError('action twists must be an (n, 6) array')
        if not (max_linear >= 0 and max_angular >= 0):
            raise ConfigError(f'twist limits must be >= 0, got {max_linear}, {max_angular}')
        self.tolerance = float(tolerance)
        self.stamped = stamped
        self.max_linear = float(max_linear)
        self.max_angular = float(max_angular)
        self.clamp = clamp
        self.last_vector = np.zeros(6)
        self.last_exact: int | None = None

    def _limit(self, v: FloatArray) -> FloatArray:
        out = v.copy()
        for part, limit, name in ((slice(0, 3), self.max_linear, 'linear'),
                                  (slice(3, 6), self.max_angular, 'angular')):
            # max-abs scaling first: the norm of a vector of 1e308 values would overflow
            peak = float(np.max(np.abs(v[part])))
            norm = 0.0 if peak == 0.0 else peak * float(np.linalg.norm(v[part] / peak))
            if norm <= limit:
                continue
            if not self.clamp:
                raise AdapterError(f'nominal twist {v.tolist()}: {name} norm {norm:.6g} is '
                                   f'beyond max_{name} {limit:g}')
            out[part] = v[part] / peak * (limit / (norm / peak))
        return out

    def convert(self, msg: Any) -> int:
        """Return the nearest action's index; AdapterError if malformed or out of limits."""
        try:
            v = read_twist(msg.twist if self.stamped else msg)
        except _UNREADABLE as exc:
            raise AdapterError(f'nominal twist unreadable: {exc}') from None
        return self._nearest(v)

    def convert_raw(self, buf: bytes) -> int:
        """Return the nearest action of a serialized (unstamped) ``Twist``; as ``convert``."""
        if self.stamped:
            raise AdapterError('a TwistStamped nominal is not read raw')
        try:
            v = np.array(cdr.read_twist(buf), dtype=np.float64)
        except cdr.CdrError as exc:
            raise AdapterError(f'nominal twist unreadable: {exc}') from None
        return self._nearest(v)

    def _nearest(self, v: FloatArray) -> int:
        if not np.all(np.isfinite(v)):
            raise AdapterError(f'nominal twist {v.tolist()} holds a NaN or infinite value')
        v = self._limit(v)
        with np.errstate(over='ignore'):  # without limits, huge twists give inf distances
            dists = np.sqrt(np.sum((self.actions - v) ** 2, axis=1))
        index = int(np.argmin(dists))
        if self.tolerance > 0 and dists[index] > self.tolerance:
            raise AdapterError(f'nominal twist {v.tolist()} is {dists[index]:.3g} from the '
                               f'nearest action (tolerance {self.tolerance:g})')
        self.last_vector = v
        self.last_exact = index if dists[index] <= 1e-9 else None
        return index


def twist_limits(commands: FloatArray, max_linear: float,
                 max_angular: float) -> tuple[float, float]:
    """Return the effective (linear, angular) limits: a parameter, or 0 for 1.5x the commands'.

    ``commands`` is an (n, 6) array of every configured twist (actions, stop, hold).
    """
    cmds = np.asarray(commands, dtype=np.float64).reshape(-1, 6)
    lin = max_linear or 1.5 * float(np.max(np.linalg.norm(cmds[:, :3], axis=1), initial=0.0))
    ang = max_angular or 1.5 * float(np.max(np.linalg.norm(cmds[:, 3:], axis=1), initial=0.0))
    return lin, ang
