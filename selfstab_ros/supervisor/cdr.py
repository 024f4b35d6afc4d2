"""A small, strict CDR reader and writer for the supervisor's fixed-layout messages.

The fast path of the supervisor subscribes with ``raw=True`` (rclpy hands over the serialized
bytes) and publishes pre-serialized commands, so no Python message object is built per state.
This module reads the serialized form (XCDR1, as rmw_fastrtps and rmw_cyclonedds write it: a
4-byte encapsulation header, then the fields aligned to their size relative to the body) of
``std_msgs/Float64MultiArray``, ``std_msgs/Int32`` and ``geometry_msgs/Twist``, and writes the
last two byte for byte as ``rclpy.serialization.serialize_message`` does (neither has padding),
and ``diagnostic_msgs/DiagnosticArray`` field for field (a fleet's /diagnostics of a hundred
robots without 2,600 Python message objects; its padding bytes are zeros, where rclpy leaves
whatever was in memory).

Every reader checks the header, the encapsulation kind (little or big endian CDR), every
length against the bytes there are, and raises :class:`CdrError` (an ``InvalidInputError``)
naming what was wrong; nothing here imports rclpy.

What it earns, on the benchmark it serves: ``selfstab bench fleet --robots 100 --modes fleet
fleet_msg --seconds 10`` (the fast path against ``fast_path: disabled``, side by side in one
run), three runs on a 2-core host shared with other work (load average 10-13.5): the fleet
process's CPU per answered state was 32, 36 and 44 us on this path against 55, 59 and 50 us
on the message path, 1.72x, 1.64x and 1.14x (median 1.64x; medians 36 against 55 us, 1.53x).
That host was saturated, so the runs' latencies and missed periods say nothing. It stays held
to the message path: ``test/selfstab_ros/supervisor/test_cdr.py`` (every reader against
``convert`` on ``serialize_message``'s bytes, every writer against ``serialize_message``) and
``test/selfstab_ros/ros/test_fast_path.py`` (a node on each path, the same commands).
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import InvalidInputError

FloatArray = NDArray[np.float64]

#: encapsulation kind (the header's first two bytes) -> struct / numpy byte order
_KINDS = {b'\x00\x00': '>', b'\x00\x01': '<'}
_LE = b'\x00\x01\x00\x00'
_INT32 = {'<': struct.Struct('<i'), '>': struct.Struct('>i')}
_UINT32 = {'<': struct.Struct('<I'), '>': struct.Struct('>I')}
_TWIST = {'<': struct.Struct('<6d'), '>': struct.Struct('>6d')}
_FLOAT64 = {'<': np.dtype('<f8'), '>': np.dtype('>f8')}
_TWIST_LE = struct.Struct('<4s6d')
_INT32_LE = struct.Struct('<4si')
_UINT32_LE = struct.Struct('<I')
_TIME_LE = struct.Struct('<4siI')  # the header, then builtin_interfaces/Time (sec, nanosec)
_PADS = (b'', b'\0', b'\0\0', b'\0\0\0')
#: the common state: little endian, no layout dimensions (header, ndims 0), then data_offset
#: and the data length at 12, the values at 20 (the body's offset 16 is 8-aligned)
_PLAIN_LE = _LE + b'\x00\x00\x00\x00'
_PLAIN_VALUES = {k: struct.Struct(f'<{k}d') for k in range(1, 17)}
#: bytes a writer may leave after the last field (padding to 4 or 8 bytes)
_MAX_TRAILING = 7


class CdrError(InvalidInputError):
    """Serialized bytes that are not the message type's CDR; the text says why."""


def _order(buf: bytes, what: str) -> str:
    if len(buf) < 4:
        raise CdrError(f'{what}: {len(buf)} bytes, too short for a CDR header')
    order = _KINDS.get(bytes(buf[:2]))
    if order is None:
        raise CdrError(f'{what}: encapsulation kind 0x{bytes(buf[:2]).hex()} is not CDR '
                       '(0x0000 or 0x0001)')
    return order


def _check_end(buf: bytes, end: int, what: str) -> None:
    if len(buf) < end:
        raise CdrError(f'{what}: {len(buf)} bytes, truncated (needs {end})')
    if len(buf) - end > _MAX_TRAILING:
        raise CdrError(f'{what}: {len(buf) - end} bytes after the last field')


def read_int32(buf: bytes) -> int:
    """Return the value of a serialized ``std_msgs/Int32``.

    Raises:
        CdrError: for a wrong header or length.

    """
    order = _order(buf, 'Int32')
    _check_end(buf, 8, 'Int32')
    value: int = _INT32[order].unpack_from(buf, 4)[0]
    return value


def read_twist(buf: bytes) -> tuple[float, ...]:
    """Return (linear xyz, angular xyz) of a serialized ``geometry_msgs/Twist``.

    Raises:
        CdrError: for a wrong header or length.

    """
    order = _order(buf, 'Twist')
    _check_end(buf, 52, 'Twist')
    values: tuple[float, ...] = _TWIST[order].unpack_from(buf, 4)
    return values


def read_float64_array(buf: bytes, max_values: int = 1 << 20) -> FloatArray:
    """Return the data of a serialized ``std_msgs/Float64MultiArray`` (a new array).

    The layout (dimension labels, sizes, strides, data offset) is read and checked for being
    well formed but not interpreted, as the message adapter ignores it too.

    Raises:
        CdrError: for a wrong header, a length running past the bytes, a label that is not a
            NUL-terminated string, more than ``max_values`` values, or trailing bytes.

    """
    if buf[:8] == _PLAIN_LE and len(buf) >= 16:
        # The fast case (what every rclpy publisher of an unlabelled array sends): no layout
        # to walk, so only the length is checked here; anything else takes the full reader.
        count = _UINT32['<'].unpack_from(buf, 12)[0]
        plain = _PLAIN_VALUES.get(count)
        if plain is not None and len(buf) == 20 + 8 * count and count <= max_values:
            # a tuple of Python floats makes a float64 array without the dtype argument's cost
            return np.array(plain.unpack_from(buf, 20))
    what = 'Float64MultiArray'
    order = _order(buf, what)
    u32 = _UINT32[order]
    n = len(buf)
    pos = 4  # alignment is relative to the body, which starts here (4 is 0 mod 8)
    if n < pos + 12:
        raise CdrError(f'{what}: {n} bytes, truncated (needs at least 16)')
    ndims = u32.unpack_from(buf, pos)[0]
    pos += 4
    if ndims > (n - pos) // 12:  # each dimension takes at least 12 bytes
        raise CdrError(f'{what}: layout of {ndims} dimensions in {n} bytes')
    for _ in range(ndims):
        if pos + 4 > n:
            raise CdrError(f'{what}: layout truncated at byte {pos}')
        length = u32.unpack_from(buf, pos)[0]
        pos += 4
        if length < 1 or pos + length > n or buf[pos + length - 1] != 0:
            raise CdrError(f'{what}: dimension label of {length} bytes at byte {pos} is not a '
                           'NUL-terminated string within the message')
        pos += length
        pos += -(pos - 4) % 4
        pos += 8  # size, stride
    pos += 4  # data_offset
    if pos + 4 > n:
        raise CdrError(f'{what}: {n} bytes, truncated before the data length')
    count = u32.unpack_from(buf, pos)[0]
    pos += 4
    if count > max_values:
        raise CdrError(f'{what}: {count} values, more than {max_values}')
    start = pos + (-(pos - 4) % 8)
    if count == 0:
        _check_end(buf, pos, what)
        return np.empty(0, dtype=np.float64)
    _check_end(buf, start + 8 * count, what)
    values: FloatArray = np.frombuffer(buf, dtype=_FLOAT64[order], count=count,
                                       offset=start).astype(np.float64)
    return values


def write_int32(value: int) -> bytes:
    """Return the little-endian CDR of ``std_msgs/Int32(data=value)``.

    Raises:
        CdrError: for a value that does not fit an int32.

    """
    if not -2 ** 31 <= value < 2 ** 31:
        raise CdrError(f'Int32 value {value} out of range')
    return _INT32_LE.pack(_LE, value)


def write_twist(values: tuple[float, ...] | FloatArray) -> bytes:
    """Return the little-endian CDR of a ``geometry_msgs/Twist`` (linear xyz, angular xyz).

    Raises:
        CdrError: for anything but 6 numbers.

    """
    if len(values) != 6:
        raise CdrError(f'a twist has 6 components, got {len(values)}')
    return _TWIST_LE.pack(_LE, *(float(v) for v in values))


#: one ``diagnostic_msgs/DiagnosticStatus`` as plain values:
#: ``(level, name, message, hardware_id, ((key, value), ...))``
DiagnosticFields = tuple[int, str, str, str, Sequence[tuple[str, str]]]


def write_diagnostic_array(sec: int, nanosec: int, frame_id: str,
                           statuses: Sequence[DiagnosticFields]) -> bytes:
    """Return the little-endian CDR of a ``diagnostic_msgs/DiagnosticArray``.

    ``sec``, ``nanosec``, ``frame_id``: its header; ``statuses``: one
    :data:`DiagnosticFields` per status (``level`` 0..255, a ``byte``). Strings are written as
    rclpy writes them: UTF-8 (an unencodable character replaced), cut at the first NUL.
    ``rclpy.serialization.deserialize_message`` reads back the same fields, and the length is
    ``serialize_message``'s; only the padding differs (zeros here).

    Raises:
        CdrError: for a stamp or level out of its type's range.

    """
    return DiagnosticArrayWriter(max_cached=0).write(sec, nanosec, frame_id, statuses)


class DiagnosticArrayWriter:
    """:func:`write_diagnostic_array`, reusing a status's bytes while it repeats.

    A status's CDR depends only on its fields and on where it starts modulo 4 (the alignment
    of its strings), so a fleet whose robots' statuses did not change since the last period
    writes each from the cache. At most ``max_cached`` statuses are kept (the cache is
    emptied when it would hold more: statuses that change every period cost no memory).
    """

    def __init__(self, max_cached: int = 4096) -> None:
        """Start with an empty cache of at most ``max_cached`` statuses (0: none)."""
        self.max_cached = max_cached
        self._cache: dict[tuple[Any, ...], bytes] = {}

    def write(self, sec: int, nanosec: int, frame_id: str,
              statuses: Sequence[DiagnosticFields]) -> bytes:
        """Return the CDR of the array (:func:`write_diagnostic_array`)."""
        if not (-2 ** 31 <= sec < 2 ** 31 and 0 <= nanosec < 2 ** 32):
            raise CdrError(f'header stamp {sec}.{nanosec} out of range')
        head = bytearray(_TIME_LE.pack(_LE, sec, nanosec))
        _put_string(head, frame_id)
        _put_count(head, len(statuses))
        parts = [bytes(head)]
        pos = len(head)
        cache = self._cache
        for level, name, message, hardware_id, values in statuses:
            key = (level, name, message, hardware_id, tuple(values), pos & 3)
            data = cache.get(key)
            if data is None:
                data = _status(pos, level, name, message, hardware_id, values)
                if self.max_cached:
                    if len(cache) >= self.max_cached:
                        cache.clear()
                    cache[key] = data
            parts.append(data)
            pos += len(data)
        return b''.join(parts)


def _status(pos: int, level: int, name: str, message: str, hardware_id: str,
            values: Sequence[tuple[str, str]]) -> bytes:
    """Return one DiagnosticStatus's CDR when it starts at byte ``pos`` of the message."""
    if not 0 <= level < 256:
        raise CdrError(f'diagnostic level {level} is not a byte')
    out = bytearray(pos & 3)  # stands for the bytes before it: only their length mod 4 counts
    out.append(level)  # a byte: no alignment
    _put_string(out, name)
    _put_string(out, message)
    _put_string(out, hardware_id)
    _put_count(out, len(values))
    for key, value in values:
        _put_string(out, key)
        _put_string(out, value)
    return bytes(out[pos & 3:])


def _put_count(out: bytearray, count: int) -> None:
    """Append a uint32 (a sequence length), aligned to 4 in the body (which starts at 4)."""
    out += _PADS[-len(out) & 3]
    out += _UINT32_LE.pack(count)


def _put_string(out: bytearray, text: str) -> None:
    """Append a CDR string: its aligned uint32 length with the NUL, the bytes, the NUL."""
    data = text.encode('utf-8', 'replace')
    cut = data.find(0)
    if cut >= 0:
        data = data[:cut]
    out += _PADS[-len(out) & 3]
    out += _UINT32_LE.pack(len(data) + 1)
    out += data
    out.append(0)
