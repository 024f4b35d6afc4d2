"""The supervisor's output messages, and the message classes of its parameter values.

A ``CommandEncoder`` holds one preallocated output message per configured command
(``action(index)``, ``stop``, ``hold``) and one reused message for a raw twist (``raw``); for
the fixed-layout output types (``int32``, ``twist``) it also holds every command
pre-serialized (``action_bytes``, ``stop_bytes``, ``hold_bytes``, ``raw_bytes``), what
``serialize_message`` gives for the message. This is the ROS shell's part of the adapters:
the pure side (:mod:`selfstab_ros.supervisor.adapters`) imports no message package.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.supervisor import cdr
from selfstab_ros.supervisor.adapters import (
    COMMAND_TYPES,
    RAW_COMMAND_TYPES,
    find_state_type,
)

FloatArray = NDArray[np.float64]


def message_class(type_name: str) -> Any:
    """Import and return the ROS message class of ``pkg/msg/Type``."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def state_message_class(state_type: str) -> Any:
    """Return the message class of a ``state_type`` parameter value (ConfigError if unknown)."""
    return message_class(find_state_type(state_type).message)


def command_message_class(command_type: str) -> Any:
    """Return the message class of a ``nominal_type``/``cmd_type`` parameter value."""
    try:
        type_name = COMMAND_TYPES[command_type]
    except KeyError:
        raise ConfigError(
            f'unknown command type {command_type!r}; choose one of {sorted(COMMAND_TYPES)}'
        ) from None
    return message_class(type_name)


def command_lookup(node: Any) -> Callable[[str, Any, str], Any]:
    """Return the ``resolve_commands`` lookup that declares ``commands.*`` (read-only) on ``node``.

    See :func:`selfstab_ros.supervisor.params.resolve_commands` for the names and defaults.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    def lookup(pname: str, default: Any, description: str) -> Any:
        if not node.has_parameter(pname):
            node.declare_parameter(pname, default, ParameterDescriptor(
                description=description, read_only=True))
        return node.get_parameter(pname).value
    return lookup


class CommandEncoder:
    """Preallocated output messages: one per action, plus the stop and hold commands.

    ``values`` holds, per action name and for ``stop``/``hold``, an int (``int32`` output) or a
    twist 6-vector (``twist``/``twist_stamped``). ``action(index)``, ``stop`` and ``hold`` are
    the messages to publish, ``raw(vector)`` a reused one for any twist; the caller sets the
    header stamp of ``twist_stamped`` messages before publishing (the frame id is set here).
    For ``int32`` and ``twist`` output (``serialized``) the same commands are also held as
    their CDR bytes, what ``serialize_message`` gives for the message: ``action_bytes(index)``,
    ``stop_bytes``, ``hold_bytes``, and ``raw_bytes(vector)`` serializes any twist.
    """

    def __init__(self, cmd_type: str, actions: Sequence[str],
                 values: Mapping[str, int | FloatArray], frame_id: str = '') -> None:
        """Build the messages.

        Raises:
            ConfigError: for a missing value, an int32 value out of range or a non-finite twist.

        """
        self.cmd_type = cmd_type
        self.stamped = cmd_type == 'twist_stamped'
        self.cls = command_message_class(cmd_type)
        self.actions = tuple(actions)
        keys = self.actions + ('stop', 'hold')
        missing = [k for k in keys if k not in values]
        if missing:
            raise ConfigError(f'no command value for {missing}')
        self._messages = [self._build(k, values[k], frame_id) for k in self.actions]
        self.stop = self._build('stop', values['stop'], frame_id)
        self.hold = self._build('hold', values['hold'], frame_id)
        self.vectors = np.array([np.asarray(values[k], dtype=np.float64).reshape(-1)
                                 for k in self.actions]) if cmd_type != 'int32' else None
        #: the action index the stop / hold command amounts to (None: no action's command)
        self.stop_action = self._matching_action(values, 'stop')
        self.hold_action = self._matching_action(values, 'hold')
        self._raw = self.cls()
        if self.stamped:
            self._raw.header.frame_id = frame_id
        self.serialized = cmd_type in RAW_COMMAND_TYPES
        if self.serialized:
            self._bytes = [_serialize(cmd_type, values[k]) for k in self.actions]
            self.stop_bytes = _serialize(cmd_type, values['stop'])
            self.hold_bytes = _serialize(cmd_type, values['hold'])

    def _matching_action(self, values: Mapping[str, int | FloatArray], key: str) -> int | None:
        target = np.asarray(values[key])
        return next((i for i, k in enumerate(self.actions)
                     if np.array_equal(np.asarray(values[k]), target)), None)

    def _build(self, key: str, value: int | FloatArray, frame_id: str) -> Any:
        msg = self.cls()
        if self.cmd_type == 'int32':
            if isinstance(value, np.ndarray) or not isinstance(value, (int, np.integer)):
                raise ConfigError(f'command {key!r} for int32 output must be an integer, '
                                  f'got {value!r}')
            if not -2 ** 31 <= int(value) < 2 ** 31:
                raise ConfigError(f'command {key!r} = {value} does not fit an Int32')
            msg.data = int(value)
            return msg
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ConfigError(f'command {key!r} must be a finite twist, got {value!r}')
        twist = msg.twist if self.stamped else msg
        _write_twist(twist, v)
        if self.stamped:
            msg.header.frame_id = frame_id
        return msg

    def action(self, index: int) -> Any:
        """Return the message commanding action ``index``."""
        return self._messages[index]

    def raw(self, vector: FloatArray) -> Any:
        """Return the (reused) message carrying a finite twist 6-vector as given."""
        _write_twist(self._raw.twist if self.stamped else self._raw, vector)
        return self._raw

    def action_bytes(self, index: int) -> bytes:
        """Return the serialized command of action ``index`` (``serialized`` encoders only)."""
        return self._bytes[index]

    def raw_bytes(self, vector: FloatArray) -> bytes:
        """Return the serialized ``Twist`` of a twist 6-vector (``twist`` output only)."""
        if self.cmd_type != 'twist':
            raise ConfigError(f'no serialized twist for {self.cmd_type} output')
        return cdr.write_twist(vector)


def _serialize(cmd_type: str, value: int | FloatArray) -> bytes:
    # values were checked by _build (an int32 fits, a twist is 6 finite values)
    if cmd_type == 'int32':
        return cdr.write_int32(int(value))
    return cdr.write_twist(np.asarray(value, dtype=np.float64).reshape(-1))


def _write_twist(twist: Any, v: FloatArray) -> None:
    twist.linear.x, twist.linear.y, twist.linear.z = float(v[0]), float(v[1]), float(v[2])
    twist.angular.x, twist.angular.y, twist.angular.z = float(v[3]), float(v[4]), float(v[5])
