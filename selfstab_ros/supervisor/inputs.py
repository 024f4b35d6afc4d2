"""Reading the supervisor's inputs: a state or nominal message -> what the arbiter takes.

One decoding for the node (rclpy messages, or their CDR bytes on the fast path), the offline
what-if and learning from logs (messages decoded from the log's schemas): the header check
(``state_frame_id`` / ``nominal_frame_id``, the stamp of a stamped type), the adapter, and one
rule for a bad input: whatever reading it raises (:data:`BAD_INPUT`) becomes the reason the
arbiter rejects it. A reading never raises for a malformed message; each gives a
:class:`StateReading` or :class:`NominalReading` to pass to ``Arbiter.on_state`` /
``Arbiter.on_nominal``. Pure: no rclpy, no message package.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.supervisor.adapters import AdapterError, StateAdapter

FloatArray = NDArray[np.float64]

#: what reading a malformed input may raise (an adapter's AdapterError, or a message that is
#: not what its type promises): the input is rejected with the text as the reason
BAD_INPUT = (InvalidInputError, AttributeError, TypeError, ValueError, OverflowError,
             IndexError)


class StateReading(NamedTuple):
    """A state message as the arbiter takes it: the vector, or why there is none."""

    state: FloatArray | None
    error: str
    stamp_ns: int | None  # the header stamp of a stamped type (None: unstamped)


class NominalReading(NamedTuple):
    """A nominal message as the arbiter takes it.

    ``action``: the action the published command amounts to (None: no action's, e.g. an idle
    twist passed through); ``payload``: what passing it through publishes (an action index,
    or the twist 6-vector as given).
    """

    action: int | None
    payload: Any
    error: str
    stamp_ns: int | None


def header_stamp(msg: Any, frame_id: str, what: str) -> int:
    """Return the header stamp of a stamped input in ns.

    Raises:
        AdapterError: for a ``header.frame_id`` other than ``frame_id`` (when given).

    """
    header = msg.header
    if frame_id and header.frame_id != frame_id:
        raise AdapterError(f'{what} frame_id {header.frame_id!r}, expected {frame_id!r}')
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class InputReader:
    """The supervisor's reading of its two inputs (built by ``prepare.build``).

    Args:
        state_adapter: the state adapter (``convert``, and ``convert_raw`` on the fast path).
        nominal_adapter: the nominal adapter (an index or a twist adapter).
        state_frame_id: stamped states: the frame they must be in ('' any); None: unstamped.
        nominal_frame_id: the same for the nominal.
        index_payload: passing a nominal through publishes its action index (``int32`` input
            or output); else the twist as given (``last_vector``) and, as the action, the
            action whose twist it equals (``last_exact``).

    """

    __slots__ = ('state_adapter', 'nominal_adapter', 'state_frame_id', 'nominal_frame_id',
                 'index_payload')

    def __init__(self, state_adapter: StateAdapter, nominal_adapter: Any, *,
                 state_frame_id: str | None, nominal_frame_id: str | None,
                 index_payload: bool) -> None:
        """Keep the adapters and the header rules."""
        self.state_adapter = state_adapter
        self.nominal_adapter = nominal_adapter
        self.state_frame_id = state_frame_id
        self.nominal_frame_id = nominal_frame_id
        self.index_payload = index_payload

    def state(self, msg: Any) -> StateReading:
        """Read a state message."""
        stamp = None
        try:
            if self.state_frame_id is not None:
                stamp = header_stamp(msg, self.state_frame_id, 'state')
            return StateReading(self.state_adapter.convert(msg), '', stamp)
        except BAD_INPUT as exc:
            return StateReading(None, str(exc), stamp)

    def state_raw(self, buf: bytes) -> StateReading:
        """Read the CDR bytes of an unstamped state (the fast path's raw subscription)."""
        try:
            return StateReading(self.state_adapter.convert_raw(buf),  # type: ignore[attr-defined]
                                '', None)
        except BAD_INPUT as exc:
            return StateReading(None, str(exc), None)

    def nominal(self, msg: Any) -> NominalReading:
        """Read a nominal message."""
        stamp = None
        try:
            if self.nominal_frame_id is not None:
                stamp = header_stamp(msg, self.nominal_frame_id, 'nominal')
            action, payload = self.nominal_value(msg)
            return NominalReading(action, payload, '', stamp)
        except BAD_INPUT as exc:
            return NominalReading(None, None, str(exc), stamp)

    def nominal_raw(self, buf: bytes) -> NominalReading:
        """Read the CDR bytes of an unstamped nominal (the fast path's raw subscription)."""
        try:
            action, payload = self.nominal_value(buf, raw=True)
            return NominalReading(action, payload, '', None)
        except BAD_INPUT as exc:
            return NominalReading(None, None, str(exc), None)

    def nominal_value(self, msg: Any, *, raw: bool = False) -> tuple[int | None, Any]:
        """Return ``(action, payload)`` of a nominal (``raw``: its CDR bytes).

        Raises:
            AdapterError: for a malformed, unknown or out-of-limits command.

        """
        adapter = self.nominal_adapter
        index = adapter.convert_raw(msg) if raw else adapter.convert(msg)
        if self.index_payload:
            return index, index
        return adapter.last_exact, adapter.last_vector.copy()


def command_value(msg: Any, cmd_type: str) -> Any:
    """Return what a recorded ``cmd`` message publishes, as ``Supervision.command_value`` does.

    The Int32 value, or the twist as a 6-tuple of floats (``twist_stamped``: its ``twist``).

    Raises:
        AdapterError: for a message that is not of ``cmd_type``.

    """
    try:
        if cmd_type == 'int32':
            return int(msg.data)
        twist = msg.twist if cmd_type == 'twist_stamped' else msg
        lin, ang = twist.linear, twist.angular
        return (float(lin.x), float(lin.y), float(lin.z), float(ang.x), float(ang.y),
                float(ang.z))
    except BAD_INPUT as exc:
        raise AdapterError(f'a cmd that is no {cmd_type} message: {exc}') from None
