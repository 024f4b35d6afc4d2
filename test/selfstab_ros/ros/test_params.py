"""The one parameter spec: types, checks, file values, the docs table and per-topic QoS."""
from __future__ import annotations

import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.paramspec import (
    ParamSpec,
    QosDefault,
    QosParams,
    qos_specs,
    read_qos,
    table,
    values_from_flat,
)
from selfstab_ros.ros.params import qos_profile

SPECS = (
    ParamSpec('rate', 10.0, 'steps per second', low=0.5, high=100.0),
    ParamSpec('count', 3, 'how many', True, 1, 9),
    ParamSpec('mode', 'a', 'which | what', choices=('a', 'b')),
    ParamSpec('names', [], 'names', True, array_type='string'),
    ParamSpec('on', True, 'switch'),
)


def test_the_type_comes_from_the_default_and_checks_name_the_value():
    assert [s.type for s in SPECS] == ['double', 'integer', 'string', 'string_array', 'bool']
    assert [s.dynamic for s in SPECS] == [True, False, True, False, True]
    assert SPECS[0].check(0.1) == 'rate = 0.1 is out of range [0.5, 100]'
    assert SPECS[2].check('c') == "mode must be one of ['a', 'b'], got 'c'"
    assert SPECS[1].check(9) == '' and SPECS[4].check(False) == ''
    with pytest.raises(ConfigError, match='no ROS type'):
        _ = ParamSpec('bad', [], 'a list without array_type').type


def test_file_values_are_typed_and_checked_with_the_source_named():
    values = values_from_flat(SPECS, {'rate': 20, 'names': ['x']}, 'robot.yaml')
    assert values == {'rate': 20.0, 'count': 3, 'mode': 'a', 'names': ['x'], 'on': True}
    assert isinstance(values['rate'], float)
    with pytest.raises(ConfigError, match=r"^robot.yaml: count = 'x' is not of the type"):
        values_from_flat(SPECS, {'count': 'x'}, 'robot.yaml')
    with pytest.raises(ConfigError, match=r'^robot.yaml: on = 1 is not of the type'):
        values_from_flat(SPECS, {'on': 1}, 'robot.yaml')
    with pytest.raises(ConfigError, match=r'^robot.yaml: count = 10 is out of range \[1, 9\]'):
        values_from_flat(SPECS, {'count': 10}, 'robot.yaml')


def test_the_table_has_one_row_per_parameter_with_its_constraints():
    lines = table(SPECS).splitlines()
    assert lines[0].startswith('| parameter | type | default |') and len(lines) == 2 + len(SPECS)
    assert lines[3] == '| `count` | integer | `3` | [1, 9], read-only | how many |'
    assert lines[4] == "| `mode` | string | `'a'` | a / b | which \\| what |"


def test_qos_parameters_per_topic_make_the_profile():
    specs = qos_specs({'state': QosDefault(), 'events': QosDefault(100, 'best_effort',
                                                                    'transient_local')})
    assert [s.name for s in specs] == [
        'qos.state.reliability', 'qos.state.depth', 'qos.state.durability',
        'qos.events.reliability', 'qos.events.depth', 'qos.events.durability']
    assert all(s.read_only for s in specs)
    values = {s.name: s.default for s in specs}
    qos = read_qos(values, ['state', 'events'])
    assert qos['events'] == QosParams('best_effort', 100, 'transient_local')
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    profile = qos_profile(qos['events'])
    assert profile.depth == 100 and profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos_profile(qos['state']).reliability == ReliabilityPolicy.RELIABLE
    assert specs[1].check(0) == 'qos.state.depth = 0 is out of range [1, 100000]'
