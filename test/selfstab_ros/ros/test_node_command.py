"""The node executables' command line, read before rclpy starts: --help and the -p check."""
from __future__ import annotations

import pytest

from selfstab_ros.paramspec import ParamSpec
from selfstab_ros.ros.node_command import (
    Executable,
    check,
    help_text,
    non_ros_arguments,
    wants_help,
)

NODE = Executable('probe', 'The probe: ``x`` in :mod:`selfstab_ros.core`.\n\nMore detail.', (
    ParamSpec('rate_hz', 10.0, 'how often', low=0.1, high=100.0),
    ParamSpec('nudge_period', 1, 'steps per nudge'),
    ParamSpec('names', [], 'the names', array_type='string'),
), patterns=(('commands.*.linear.*', 'double'), ('commands.*', 'integer')), nodes=('helper',))


def argv(*rules: str) -> list[str]:
    return ['probe', '--ros-args', *[part for r in rules for part in ('-p', r)]]


@pytest.mark.parametrize('args', [
    argv('rate_hz:=5.0', 'nudge_period:=3', "names:=['a', 'b']", 'use_sim_time:=true'),
    argv('commands.N:=2', 'commands.N.linear.x:=0.5'),
    argv('other:no_such:=1'),  # another node's rule: rcl gives it to that node only
    ['probe', '--ros-args', '-r', '__ns:=/r0', '--params-file', 'config/supervisor_grid.yaml'],
    ['probe'],
])
def test_rules_of_the_node_pass(args):
    assert check(args, NODE) == ''


@pytest.mark.parametrize('args, line', [
    (argv('nudge_period:=abc'), "-p nudge_period: 'abc' is a string; the parameter is an "
                                'integer'),
    (argv('rate_hz:=5'), '-p rate_hz: 5 is an integer; the parameter is a double: write 5.0'),
    (argv('nudge_perod:=3'), '-p nudge_perod: probe has no parameter nudge_perod; did you '
                             'mean nudge_period?'),
    (argv('zzz:=3'), '-p zzz: probe has no parameter zzz; --help lists them'),
    (argv('probe:zzz:=3'), '-p zzz: probe has no parameter zzz; --help lists them'),
    (argv('helper:zzz:=3'), '-p zzz: probe has no parameter zzz; --help lists them'),
    (['probe', '--ros-args', '-r', '__node:=renamed', '-p', 'renamed:zzz:=3'],
     '-p zzz: probe has no parameter zzz; --help lists them'),
    (argv('commands.N:=x'), "-p commands.N: 'x' is a string; the parameter is an integer"),
    (['probe', '--frobnicate', '--ros-args', '-p', 'rate_hz:=5.0'],
     'unrecognized arguments: --frobnicate (ROS arguments follow --ros-args; --help lists '
     'the parameters)'),
])
def test_a_bad_rule_or_argument_is_one_line(args, line):
    assert check(args, NODE) == line


def test_help_is_asked_outside_the_ros_arguments_only():
    assert wants_help(['probe', '--help']) and wants_help(['probe', '--ros-args', '--', '-h'])
    assert not wants_help(['probe', '--ros-args', '-p', 'x:=1'])
    assert non_ros_arguments(['probe', 'a', '--ros-args', '-p', 'x:=1', '--', 'b']) == ['a', 'b']


def test_help_shows_the_usage_the_summary_in_plain_text_and_every_parameter():
    text = help_text(NODE)
    assert text.startswith('usage: ros2 run selfstab_ros probe [--help] [--ros-args ')
    assert 'The probe: x in selfstab_ros.core.' in text and 'More detail' not in text
    for name in ('rate_hz', 'nudge_period', 'names'):
        assert f'| `{name}` |' in text
    assert '| `rate_hz` | double | `10.0` | [0.1, 100] |' in text
    assert 'commands.*.linear.* (double)' in text
