"""Message <-> vector adapters, without spinning anything."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Pose2D, PoseStamped, Twist, TwistStamped
from hypothesis import given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.ros.commands import CommandEncoder
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor.adapters import (
    STATE_TYPES,
    AdapterError,
    ArrayStateAdapter,
    IndexNominalAdapter,
    Quantizer,
    TwistNominalAdapter,
    make_state_adapter,
    stamp_ns,
    twist_vector,
    yaw_from_quaternion,
)

ROOT = Path(__file__).resolve().parents[3]


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


@given(st.floats(-math.pi + 1e-6, math.pi - 1e-6))
def test_yaw_round_trips_through_a_quaternion(yaw):
    assert yaw_from_quaternion(*quaternion_of_yaw(yaw)) == pytest.approx(yaw, abs=1e-9)


def test_array_state_checks_length_and_finiteness():
    adapter = ArrayStateAdapter(2)
    assert adapter.convert(Float64MultiArray(data=[3.0, 4.0])).tolist() == [3.0, 4.0]
    with pytest.raises(AdapterError, match='3 values, expected 2'):
        adapter.convert(Float64MultiArray(data=[1.0, 2.0, 3.0]))
    with pytest.raises(AdapterError, match='NaN or infinite'):
        adapter.convert(Float64MultiArray(data=[1.0, math.nan]))
    with pytest.raises(InvalidInputError):  # AdapterError is the core's InvalidInputError
        adapter.convert(Float64MultiArray(data=[math.inf, 1.0]))


def test_odometry_default_fields_read_position_and_yaw():
    adapter = make_state_adapter('odometry', 3)
    msg = Odometry()
    msg.pose.pose.position.x, msg.pose.pose.position.y = 1.5, -2.0
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = quaternion_of_yaw(0.75)
    assert adapter.convert(msg) == pytest.approx([1.5, -2.0, 0.75])


def test_field_paths_with_an_explicit_quaternion_path_and_velocities():
    adapter = make_state_adapter('odometry', 3, ['twist.twist.linear.x',
                                                 'pose.pose.orientation.yaw',
                                                 'pose.pose.position.z'])
    msg = Odometry()
    msg.twist.twist.linear.x = 0.25
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = quaternion_of_yaw(-1.0)
    assert adapter.convert(msg) == pytest.approx([0.25, -1.0, 0.0])


def test_pose_stamped_and_pose2d_defaults():
    pose = PoseStamped()
    pose.pose.position.x = 2.0
    pose.pose.orientation.w = 1.0
    assert make_state_adapter('pose_stamped', 3).convert(pose).tolist() == [2.0, 0.0, 0.0]
    assert make_state_adapter('pose2d', 3).convert(Pose2D(x=1.0, y=2.0, theta=0.5)).tolist() \
        == [1.0, 2.0, 0.5]


def test_bad_field_configurations_are_config_errors():
    with pytest.raises(ConfigError, match='not a numeric field'):
        make_state_adapter('odometry', 1, ['pose.pose.nothing.x'])
    with pytest.raises(ConfigError, match='model state has 2'):
        make_state_adapter('odometry', 2)
    with pytest.raises(ConfigError, match='not a dotted field path'):
        make_state_adapter('pose2d', 1, ['x; import os'])
    with pytest.raises(ConfigError, match='needs a path to a quaternion'):
        make_state_adapter('pose2d', 1, ['yaw'])
    with pytest.raises(ConfigError, match='unknown state_type'):
        make_state_adapter('laser', 2)
    with pytest.raises(ConfigError, match='leave them empty'):
        make_state_adapter('float64_multi_array', 2, ['data'])


def test_non_finite_field_values_are_rejected():
    msg = Odometry()
    msg.pose.pose.position.x = math.nan
    msg.pose.pose.orientation.w = 1.0
    with pytest.raises(AdapterError, match='NaN'):
        make_state_adapter('odometry', 3).convert(msg)


def test_quantizer_maps_to_the_nearest_cell_centre():
    q = Quantizer.build([0.5], [1.0], 2)
    assert q(np.array([1.0, 1.24])).tolist() == [0.0, 0.0]
    assert q(np.array([1.26, 0.74])).tolist() == [1.0, -1.0]
    assert Quantizer.build([], [], 2) is None
    with pytest.raises(ConfigError, match='has 3 values'):
        Quantizer.build([1.0, 1.0, 1.0], [], 2)
    with pytest.raises(ConfigError, match='> 0'):
        Quantizer.build([0.0], [], 2)
    adapter = make_state_adapter('pose2d', 2, ['x', 'y'], Quantizer.build([1.0], [0.0], 2))
    assert adapter.convert(Pose2D(x=7.6, y=3.4)).tolist() == [8.0, 3.0]


def test_index_nominal_rejects_unknown_indices():
    adapter = IndexNominalAdapter(4)
    assert adapter.convert(Int32(data=3)) == 3
    for bad in (-1, 4, 2 ** 31 - 1):
        with pytest.raises(AdapterError, match='unknown action index'):
            adapter.convert(Int32(data=bad))


def test_twist_nominal_maps_to_the_nearest_action_within_tolerance():
    actions = np.array([twist_vector({'linear.x': 0.5}), twist_vector({'linear.x': -0.5}),
                        twist_vector({'angular.z': -1.0}), twist_vector({'angular.z': 1.0})])
    adapter = TwistNominalAdapter(actions, tolerance=0.3)
    msg = Twist()
    msg.linear.x = 0.4
    assert adapter.convert(msg) == 0 and adapter.last_vector[0] == 0.4
    msg.linear.x, msg.angular.z = 0.0, 0.9
    assert adapter.convert(msg) == 3
    msg.angular.z = 0.0
    with pytest.raises(AdapterError, match='tolerance'):
        adapter.convert(msg)
    msg.linear.x = math.nan
    with pytest.raises(AdapterError, match='NaN'):
        adapter.convert(msg)
    stamped = TwistStamped()
    stamped.twist.linear.x = -0.6
    assert TwistNominalAdapter(actions, stamped=True).convert(stamped) == 1


def test_twist_vector_rejects_unknown_components_and_non_finite_values():
    with pytest.raises(ConfigError, match='unknown twist component'):
        twist_vector({'linear.w': 1.0})
    with pytest.raises(ConfigError, match='not finite'):
        twist_vector({'linear.x': math.inf})


def test_int32_encoder_holds_one_message_per_command_and_finds_the_stop_action():
    enc = CommandEncoder('int32', ('noop', 'left', 'main', 'right'),
                         {'noop': 0, 'left': 1, 'main': 2, 'right': 3, 'stop': 0, 'hold': 0})
    assert [enc.action(i).data for i in range(4)] == [0, 1, 2, 3]
    assert enc.stop.data == 0 and enc.stop_action == 0 and enc.hold_action == 0
    grid = CommandEncoder('int32', ('N', 'S'), {'N': 0, 'S': 1, 'stop': -1, 'hold': -1})
    assert grid.stop.data == -1 and grid.stop_action is None
    with pytest.raises(ConfigError, match='no command value'):
        CommandEncoder('int32', ('N',), {'N': 0, 'stop': -1})
    with pytest.raises(ConfigError, match='does not fit'):
        CommandEncoder('int32', ('N',), {'N': 2 ** 40, 'stop': -1, 'hold': -1})


def test_twist_encoders_write_finite_twists_and_frames():
    values = {'fwd': twist_vector({'linear.x': 0.5}), 'stop': np.zeros(6), 'hold': np.zeros(6)}
    enc = CommandEncoder('twist_stamped', ('fwd',), values, frame_id='base_link')
    assert enc.action(0).twist.linear.x == 0.5 and enc.action(0).header.frame_id == 'base_link'
    assert enc.raw(np.array([0.1, 0, 0, 0, 0, 0.2])).twist.angular.z == 0.2
    with pytest.raises(ConfigError, match='finite twist'):
        CommandEncoder('twist', ('fwd',), {**values, 'fwd': np.array([math.nan] * 6)})


def test_stamp_ns_of_stamped_and_plain_messages():
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 2, 5
    assert stamp_ns(msg) == 2_000_000_005
    assert stamp_ns(Float64MultiArray()) is None


def test_parameter_schema_checks_choices_and_ranges():
    assert supervisor_params.check('strategy', 'field') == ''
    assert 'one of' in supervisor_params.check('strategy', 'bogus')
    assert 'out of range' in supervisor_params.check('nudge_period', 0)
    assert supervisor_params.check('not_a_parameter', 1) == ''
    names = [s.name for s in supervisor_params.PARAMETERS]
    assert len(names) == len(set(names))
    assert all(s.description for s in supervisor_params.PARAMETERS)


def test_adapters_and_parameter_schema_import_without_rclpy():
    import subprocess
    import sys
    code = ('import sys, selfstab_ros.supervisor.adapters, selfstab_ros.supervisor.params; '
            'sys.exit(int("rclpy" in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code], timeout=60).returncode == 0


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5),
       st.integers(1, 4))
def test_array_state_returns_a_finite_vector_of_the_dimension_or_rejects(values, dim):
    try:
        out = ArrayStateAdapter(dim).convert(Float64MultiArray(data=values))
    except AdapterError:
        assert len(values) != dim or not all(math.isfinite(v) for v in values)
    else:
        assert out.shape == (dim,) and np.all(np.isfinite(out))
        assert out.tolist() == values


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=6, max_size=6))
def test_twist_nominal_gives_a_known_action_or_rejects(components):
    actions = np.array([twist_vector({'linear.x': 0.5}), twist_vector({'angular.z': 1.0})])
    msg = Twist()
    (msg.linear.x, msg.linear.y, msg.linear.z,
     msg.angular.x, msg.angular.y, msg.angular.z) = components
    try:
        index = TwistNominalAdapter(actions).convert(msg)
    except AdapterError:
        assert not all(math.isfinite(v) for v in components)
    else:
        assert index in (0, 1)


def test_twist_limits_reject_by_default_and_clamp_when_asked():
    from selfstab_ros.supervisor.adapters import twist_limits
    actions = np.array([[0.5, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1.0]])
    lin, ang = twist_limits(actions, 0.0, 0.0)
    assert (lin, ang) == (0.75, 1.5)  # 1.5 x the longest configured command
    huge = Twist()
    huge.linear.x = 1e308
    huge.linear.y = -1e308
    with pytest.raises(AdapterError, match='max_linear'):
        TwistNominalAdapter(actions, max_linear=lin, max_angular=ang).convert(huge)
    clamp = TwistNominalAdapter(actions, max_linear=lin, max_angular=ang, clamp=True)
    assert clamp.convert(huge) == 0
    assert np.all(np.isfinite(clamp.last_vector))
    assert np.linalg.norm(clamp.last_vector[:3]) == pytest.approx(0.75)
    assert clamp.last_exact is None  # a clamped twist is no action's
    ok = Twist()
    ok.angular.z = 1.0
    assert clamp.convert(ok) == 1 and clamp.last_exact == 1


def test_parameter_files_are_read_without_ros_and_checked(tmp_path):
    from selfstab_ros.supervisor.params import load_params_file, params_from_values
    p, flat = load_params_file(ROOT / 'config' / 'supervisor_grid.yaml')
    assert p.strategy == 'field' and p.actions == ('N', 'S', 'E', 'W')
    assert flat['commands.stop'] == -1 and flat['qos.cmd.depth'] == 10
    with pytest.raises(ConfigError, match='nudge_period'):
        params_from_values({'nudge_period': 0})
    with pytest.raises(ConfigError, match='rate_hz'):
        params_from_values({'rate_hz': 'fast'})
    bad = tmp_path / 'bad.yaml'
    bad.write_text('just a string')
    with pytest.raises(ConfigError, match='bad.yaml'):
        load_params_file(bad)
    with pytest.raises(ConfigError, match='missing.yaml'):
        load_params_file(tmp_path / 'missing.yaml')


_NUMBERS = {'double', 'float', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64',
            'uint64'}


def _numeric_paths(cls, prefix=''):
    import importlib
    out = set()
    for name, kind in cls.get_fields_and_field_types().items():
        if kind in _NUMBERS:
            out.add(prefix + name)
        elif '/' in kind and '[' not in kind and '<' not in kind:
            package, sub = kind.split('/')
            inner = getattr(importlib.import_module(f'{package}.msg'), sub)
            out |= _numeric_paths(inner, f'{prefix}{name}.')
    return out


@pytest.mark.parametrize('name', sorted(STATE_TYPES))
def test_the_field_table_is_the_message_definitions(name):
    """The adapters check field paths against a table, not the message classes: the table
    must name exactly the numeric scalar fields of each type's message."""
    import importlib
    kind = STATE_TYPES[name]
    package, _, cls_name = kind.message.split('/')
    cls = getattr(importlib.import_module(f'{package}.msg'), cls_name)
    expected = set() if name == 'float64_multi_array' else _numeric_paths(cls)
    assert set(kind.numbers) == expected
    if kind.orientation:
        assert f'{kind.orientation}.w' in kind.numbers
    for field in kind.default_fields or ():
        assert field in kind.numbers or field == 'yaw'
