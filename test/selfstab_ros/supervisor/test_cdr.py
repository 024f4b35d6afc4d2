"""The fast path's CDR reader and writer against rclpy's own serialization, and hostile bytes.

Every message here is serialized by ``rclpy.serialization.serialize_message`` (the bytes a
publisher of the message path sends); the reader must give back exactly the values, the writer
exactly the bytes, and anything else must be a CdrError or AdapterError with the message
path's text, never another exception.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, Int32, MultiArrayDimension

from selfstab_ros.ros.commands import CommandEncoder
from selfstab_ros.supervisor import cdr
from selfstab_ros.supervisor.adapters import (
    AdapterError,
    ArrayStateAdapter,
    IndexNominalAdapter,
    Quantizer,
    TwistNominalAdapter,
)

U32 = st.integers(0, 2 ** 32 - 1)
LABELS = st.text(st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',)),
                 max_size=12)
FLOATS = st.floats(allow_nan=True, allow_infinity=True)
DIMS = st.lists(st.tuples(LABELS, U32, U32), max_size=4)


def array_msg(data, dims=(), offset=0) -> Float64MultiArray:
    msg = Float64MultiArray(data=[float(v) for v in data])
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = offset
    return msg


def same_floats(a, b) -> bool:
    """Bit for bit (NaN payloads included)."""
    return np.asarray(a, dtype='<f8').tobytes() == np.asarray(b, dtype='<f8').tobytes()


def big_endian(data, dims=(), offset=0) -> bytes:
    """A Float64MultiArray in big-endian CDR, written by hand (rmw writes little endian)."""
    out = bytearray(b'\x00\x00\x00\x00')
    out += struct.pack('>I', len(dims))
    for label, size, stride in dims:
        raw = label.encode() + b'\x00'
        out += struct.pack('>I', len(raw)) + raw
        out += b'\x00' * (-(len(out) - 4) % 4)
        out += struct.pack('>II', size, stride)
    out += struct.pack('>II', offset, len(data))
    out += b'\x00' * (-(len(out) - 4) % 8)
    out += struct.pack(f'>{len(data)}d', *data)
    return bytes(out)


@settings(max_examples=300, deadline=None)
@given(st.lists(FLOATS, max_size=40), DIMS, U32)
def test_the_reader_gives_back_every_serialized_array(data, dims, offset):
    buf = serialize_message(array_msg(data, dims, offset))
    assert same_floats(cdr.read_float64_array(buf), data)
    assert same_floats(cdr.read_float64_array(big_endian(data, dims, offset)), data)


@settings(max_examples=200, deadline=None)
@given(st.integers(-2 ** 31, 2 ** 31 - 1))
def test_int32_bytes_are_rclpys_exactly(value):
    buf = serialize_message(Int32(data=value))
    assert cdr.write_int32(value) == buf
    assert cdr.read_int32(buf) == value


@settings(max_examples=200, deadline=None)
@given(st.lists(FLOATS, min_size=6, max_size=6))
def test_twist_bytes_are_rclpys_exactly(values):
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = values[:3]
    msg.angular.x, msg.angular.y, msg.angular.z = values[3:]
    buf = serialize_message(msg)
    assert cdr.write_twist(values) == buf
    assert same_floats(cdr.read_twist(buf), values)


def test_out_of_range_int32_and_short_twists_are_refused():
    with pytest.raises(cdr.CdrError, match='out of range'):
        cdr.write_int32(2 ** 31)
    with pytest.raises(cdr.CdrError, match='6 components'):
        cdr.write_twist((1.0, 2.0))


@pytest.mark.parametrize('data, dims', [([1.0, 2.0], ()), ([8.0], [('row', 3, 3)]),
                                        ([1.0, 2.0, 3.0], [('ab', 1, 2), ('cde', 3, 4)])])
def test_every_truncation_and_extra_bytes_are_refused(data, dims):
    buf = serialize_message(array_msg(data, dims))
    for n in range(len(buf)):
        with pytest.raises(cdr.CdrError):
            cdr.read_float64_array(buf[:n])
    with pytest.raises(cdr.CdrError, match='after the last field'):
        cdr.read_float64_array(buf + bytes(8))
    for reader, good in ((cdr.read_int32, serialize_message(Int32(data=3))),
                         (cdr.read_twist, serialize_message(Twist()))):
        for n in range(len(good)):
            with pytest.raises(cdr.CdrError):
                reader(good[:n])
        with pytest.raises(cdr.CdrError, match='after the last field'):
            reader(good + bytes(8))


def test_an_empty_array_reads_with_or_without_its_padding():
    buf = serialize_message(array_msg([]))
    assert cdr.read_float64_array(buf).shape == (0,)
    assert cdr.read_float64_array(buf[:16]).shape == (0,)


def test_hostile_headers_dims_labels_and_counts_are_refused():
    good = bytearray(serialize_message(array_msg([1.0, 2.0], [('ab', 2, 2)])))
    cases = {
        'encapsulation kind': b'\x00\x07' + bytes(good[2:]),  # not CDR (e.g. PL_CDR)
        'dimensions in': bytes(good[:4]) + struct.pack('<I', 2 ** 32 - 1) + bytes(good[8:]),
        'NUL-terminated': bytes(good[:8]) + struct.pack('<I', 2 ** 31) + bytes(good[12:]),
        'values, more than': bytes(good[:28]) + struct.pack('<I', 2 ** 30) + bytes(good[32:]),
    }
    unterminated = bytearray(good)
    unterminated[14] = ord('x')  # the label's NUL
    cases['NUL-terminated '] = bytes(unterminated)
    for why, buf in cases.items():
        with pytest.raises(cdr.CdrError, match=why.strip()):
            cdr.read_float64_array(buf)
    short = bytes(good[:28]) + struct.pack('<I', 5) + bytes(good[32:])  # 5 values, 2 there
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.read_float64_array(short)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=96))
def test_random_bytes_are_values_or_a_cdr_error(buf):
    for reader in (cdr.read_float64_array, cdr.read_int32, cdr.read_twist):
        try:
            reader(buf)
        except cdr.CdrError:
            pass


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.integers(-30, 30).map(float), FLOATS), max_size=4), DIMS,
       st.booleans())
def test_the_raw_state_adapter_agrees_with_the_message_one(data, dims, quantize):
    adapter = ArrayStateAdapter(2, Quantizer.build((0.5,), (0.0,), 2) if quantize else None)
    msg = array_msg(data, dims)
    try:
        expected = adapter.convert(msg)
    except AdapterError as exc:
        with pytest.raises(AdapterError) as raised:
            adapter.convert_raw(serialize_message(msg))
        assert str(raised.value) == str(exc)
        return
    assert same_floats(adapter.convert_raw(serialize_message(msg)), expected)


def test_bad_bytes_of_a_state_say_unreadable():
    with pytest.raises(AdapterError, match='state data unreadable: Float64MultiArray: 3 bytes'):
        ArrayStateAdapter(2).convert_raw(b'\x00\x01\x00')


@settings(max_examples=200, deadline=None)
@given(st.integers(-2 ** 31, 2 ** 31 - 1))
def test_the_raw_index_adapter_agrees_with_the_message_one(value):
    adapter = IndexNominalAdapter(4)
    msg = Int32(data=value)
    try:
        expected = adapter.convert(msg)
    except AdapterError as exc:
        with pytest.raises(AdapterError, match=str(exc)):
            adapter.convert_raw(serialize_message(msg))
        return
    assert adapter.convert_raw(serialize_message(msg)) == expected


ACTION_TWISTS = np.array([[0.5, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, -1.0]])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.floats(-2, 2), FLOATS), min_size=6, max_size=6),
       st.booleans(), st.sampled_from([0.0, 0.3]))
def test_the_raw_twist_adapter_agrees_with_the_message_one(values, clamp, tolerance):
    def make():
        return TwistNominalAdapter(ACTION_TWISTS, tolerance, max_linear=1.0, max_angular=1.5,
                                   clamp=clamp)
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = values[:3]
    msg.angular.x, msg.angular.y, msg.angular.z = values[3:]
    by_msg, by_raw = make(), make()
    try:
        expected = by_msg.convert(msg)
    except AdapterError as exc:
        with pytest.raises(AdapterError) as raised:
            by_raw.convert_raw(serialize_message(msg))
        assert str(raised.value) == str(exc)
        return
    assert by_raw.convert_raw(serialize_message(msg)) == expected
    assert same_floats(by_raw.last_vector, by_msg.last_vector)
    assert by_raw.last_exact == by_msg.last_exact


def test_a_stamped_twist_adapter_is_not_read_raw():
    with pytest.raises(AdapterError, match='not read raw'):
        TwistNominalAdapter(ACTION_TWISTS, stamped=True).convert_raw(
            serialize_message(Twist()))


def test_the_encoders_bytes_are_its_messages_serialized():
    ints = CommandEncoder('int32', ('N', 'S'), {'N': 0, 'S': 1, 'stop': -1, 'hold': 2 ** 31 - 1})
    assert ints.serialized
    assert [ints.action_bytes(i) for i in range(2)] == [
        serialize_message(ints.action(i)) for i in range(2)]
    assert ints.stop_bytes == serialize_message(ints.stop)
    assert ints.hold_bytes == serialize_message(ints.hold)
    values = {'fwd': ACTION_TWISTS[0], 'left': ACTION_TWISTS[1], 'stop': np.zeros(6),
              'hold': np.array([0.1, 0, 0, 0, 0, math.pi])}
    twists = CommandEncoder('twist', ('fwd', 'left'), values)
    assert twists.action_bytes(1) == serialize_message(twists.action(1))
    assert twists.hold_bytes == serialize_message(twists.hold)
    v = np.array([0.25, -0.0, 1e-300, 3.0, -2.5, 0.125])
    assert twists.raw_bytes(v) == serialize_message(twists.raw(v))
    assert deserialize_message(twists.raw_bytes(v), Twist).angular.y == -2.5
    stamped = CommandEncoder('twist_stamped', ('fwd', 'left'), values, 'base_link')
    assert not stamped.serialized


def test_the_cdr_module_is_pure():
    import subprocess
    import sys
    code = ('import sys, selfstab_ros.supervisor.cdr; '
            "print(sorted(m for m in ('rclpy', 'std_msgs', 'geometry_msgs') if m in sys.modules))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]'


@settings(max_examples=200, deadline=None)
@given(st.lists(FLOATS, min_size=1, max_size=20), st.integers(0, 2 ** 32 - 1))
def test_the_plain_case_reads_as_its_big_endian_twin_through_the_full_reader(data, offset):
    """Unlabelled little-endian arrays take the short cut; its big-endian twin cannot."""
    buf = serialize_message(array_msg(data, (), offset))
    fast = cdr.read_float64_array(buf)
    assert fast.dtype == np.float64 and fast.flags.writeable and same_floats(fast, data)
    assert same_floats(cdr.read_float64_array(big_endian(data, (), offset)), fast)
    assert same_floats(cdr.read_float64_array(buf + bytes(4)), fast)  # padding: full reader
    with pytest.raises(cdr.CdrError, match='more than'):
        cdr.read_float64_array(buf, max_values=len(data) - 1)
    # a wrong data length in the short cut's bytes is the full reader's refusal
    wrong = bytearray(buf)
    wrong[12:16] = struct.pack('<I', len(data) + 1)
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.read_float64_array(bytes(wrong))


# --- /diagnostics: DiagnosticArray written without message objects ------------------------

TEXT = st.text(st.characters(blacklist_categories=('Cs',)), max_size=10)  # NULs included
STATUS = st.tuples(st.integers(0, 255), TEXT, TEXT, TEXT,
                   st.lists(st.tuples(TEXT, TEXT), max_size=4).map(tuple))


def diagnostic_msg(sec, nanosec, frame_id, statuses):
    """The rclpy message of the same fields (strings cut at a NUL, as rclpy writes them)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    cut = lambda text: text.split('\x00', 1)[0]  # noqa: E731
    msg = DiagnosticArray(status=[
        DiagnosticStatus(level=bytes([level]), name=cut(name), message=cut(message),
                         hardware_id=cut(hw), values=[KeyValue(key=cut(k), value=cut(v))
                                                      for k, v in values])
        for level, name, message, hw, values in statuses])
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nanosec, cut(
        frame_id)
    return msg


@settings(max_examples=150, deadline=None)
@given(st.integers(-2 ** 31, 2 ** 31 - 1), U32, TEXT, st.lists(STATUS, max_size=5))
def test_diagnostic_arrays_read_back_as_rclpys_with_its_length(sec, nanosec, frame_id, statuses):
    from diagnostic_msgs.msg import DiagnosticArray
    buf = cdr.write_diagnostic_array(sec, nanosec, frame_id, statuses)
    expected = diagnostic_msg(sec, nanosec, frame_id, statuses)
    assert deserialize_message(buf, DiagnosticArray) == expected
    assert len(buf) == len(serialize_message(expected))  # rclpy's padding is not zeroed


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(STATUS, min_size=1, max_size=4), min_size=1, max_size=6),
       st.integers(0, 5))
def test_the_caching_writer_writes_what_the_function_writes(periods, max_cached):
    """Period after period, statuses repeated, changed, reordered: the cache changes nothing."""
    writer = cdr.DiagnosticArrayWriter(max_cached=max_cached)
    for k, statuses in enumerate(periods + periods[::-1]):
        assert writer.write(k, k, '', statuses) == cdr.write_diagnostic_array(k, k, '', statuses)
        assert len(writer._cache) <= max_cached


def test_a_repeated_status_is_written_from_the_cache_and_bad_fields_are_refused():
    writer = cdr.DiagnosticArrayWriter()
    statuses = [(0, f'/r{i}', 'safe', f'/r{i}', (('nudges', '0'),)) for i in range(3)]
    first = writer.write(1, 0, '', statuses)
    assert len(writer._cache) == 3
    assert writer.write(1, 0, '', [tuple(s) for s in statuses]) == first
    assert len(writer._cache) == 3  # equal fields at the same alignment: no new entry
    for bad in ((256, 'n', 'm', 'h', ()), (-1, 'n', 'm', 'h', ())):
        with pytest.raises(cdr.CdrError, match='not a byte'):
            cdr.write_diagnostic_array(0, 0, '', [bad])
    with pytest.raises(cdr.CdrError, match='out of range'):
        cdr.write_diagnostic_array(2 ** 31, 0, '', [])
