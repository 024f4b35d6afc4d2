"""Schemas as rosbag2 writes them, checked by two independent ROS 2 message parsers."""
from __future__ import annotations

import importlib

import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from selfstab_ros.recording.errors import SchemaNotFoundError
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos, parse_offered_qos
from selfstab_ros.recording.schemas import (
    SEPARATOR,
    dependencies,
    message_schema,
    normalize_type_name,
)

TYPES = ['std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Int32', 'std_msgs/msg/String',
         'geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped', 'nav_msgs/msg/Odometry',
         'geometry_msgs/msg/PoseStamped', 'diagnostic_msgs/msg/DiagnosticArray',
         'rosgraph_msgs/msg/Clock']


def _sample(name: str) -> object:
    pkg, ns, typ = name.split('/')
    msg = getattr(importlib.import_module(f'{pkg}.{ns}'), typ)()
    if typ == 'Float64MultiArray':
        msg.data = [1.0, 2.5]  # rosbags rejects rclpy's bytes of an empty float64[]
    return msg


@pytest.mark.parametrize('name', TYPES)
def test_schema_parses_in_rosbags_and_hash_matches(name: str) -> None:
    schema = message_schema(name)
    assert schema.name == name and schema.encoding == 'ros2msg'
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.text, name))
    # rosbags recomputes the RIHS01 hash from our text alone: the text is complete and exact
    assert schema.type_hash.startswith('RIHS01_')
    assert store.hash_rihs01(name) == schema.type_hash
    data = serialize_message(_sample(name))
    assert store.deserialize_cdr(data, name).__msgtype__ == name


@pytest.mark.parametrize('name', TYPES)
def test_schema_decodes_rclpy_bytes_with_mcap_ros2(name: str) -> None:
    schema = message_schema(name)
    decode = DecoderFactory().decoder_for(
        'cdr', Schema(id=1, name=name, encoding='ros2msg', data=schema.text.encode()))
    assert decode is not None
    decode(serialize_message(_sample(name)))


def test_dependencies_sorted_depth_first_each_once() -> None:
    text = message_schema('nav_msgs/msg/Odometry').text
    order = [line[5:] for line in text.split('\n') if line.startswith('MSG: ')]
    # rosbag2: sorted dependencies of each definition, recursing before the next sibling
    assert order == ['geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose',
                     'geometry_msgs/Point', 'geometry_msgs/Quaternion',
                     'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist',
                     'geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time']
    assert text.count(SEPARATOR + '\nMSG: ') == len(order)
    assert dependencies('Header h\nfoo/Bar[] b\nuint8 X=1\n', 'std_msgs') == [
        'foo/Bar', 'std_msgs/Header']


def test_names_and_missing_types() -> None:
    assert normalize_type_name('std_msgs/Int32') == 'std_msgs/msg/Int32'
    assert normalize_type_name('std_msgs.msg.Int32') == 'std_msgs/msg/Int32'
    with pytest.raises(SchemaNotFoundError, match='not a ROS message type'):
        normalize_type_name('Int32')
    with pytest.raises(SchemaNotFoundError, match='no definition'):
        message_schema('no_such_pkg/msg/Thing')


def test_offered_qos_yaml_round_trip_and_rosbag2_spelling() -> None:
    profiles = [QosProfile('keep_last', 10), QosProfile(reliability='best_effort',
                                                        durability='transient_local',
                                                        deadline=(1, 500))]
    text = dump_offered_qos(profiles)
    assert text.startswith('- history: keep_last\n  depth: 10\n  reliability: reliable\n')
    assert 'sec: 9223372036\n    nsec: 854775807' in text
    assert parse_offered_qos(text) == profiles
    # rosbag2 before metadata version 9 wrote enum numbers: still understood
    old = '- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n  liveliness: 1\n'
    assert parse_offered_qos(old)[0].reliability == 'best_effort'
    assert parse_offered_qos('') == []
