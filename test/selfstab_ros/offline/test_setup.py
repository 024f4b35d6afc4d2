"""Which recorded supervisor a log's offline analysis takes, and the one topic rule."""
from __future__ import annotations

import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.offline.feed import match_topic
from selfstab_ros.offline.setup import choose_config
from selfstab_ros.supervisor.config import SupervisorConfig


def config(node: str) -> list[tuple[int, SupervisorConfig]]:
    ns = node.rsplit('/', 1)[0]
    return [(1, SupervisorConfig(node, 'activated', {}, {'state': f'{ns}/state'}))]


def test_the_supervisor_is_chosen_by_name_or_state_topic_else_refused():
    fleet = {'/r0/supervisor': config('/r0/supervisor'),
             '/r1/supervisor': config('/r1/supervisor')}
    with pytest.raises(ConfigError, match=r'several supervisors \(/r0/supervisor, '
                                          r'/r1/supervisor\): choose one with --node-name'):
        choose_config(fleet, 'supervisor', None)
    assert choose_config(fleet, '/r1/supervisor', None) == fleet['/r1/supervisor']
    assert choose_config(fleet, 'supervisor', '/r0/state') == fleet['/r0/supervisor']
    assert choose_config(fleet, 'other', None) == []
    assert choose_config({'/supervisor': config('/supervisor')}, 'supervisor', None)


def test_one_rule_finds_a_topic():
    topics = ['/robot/odom', '/robot/cmd_vel', '/a/state', '/b/state']
    for name in ('odom', '/odom', 'robot/odom', '/robot/odom'):
        assert match_topic(topics, name) == '/robot/odom'
    assert match_topic(topics, 'state') is None  # two end in /state
    assert match_topic(topics, '/a/state') == '/a/state'
    assert match_topic(topics, 'scan') is None
