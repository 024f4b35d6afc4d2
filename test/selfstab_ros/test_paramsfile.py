import subprocess
import sys

import pytest

from selfstab_ros.paramsfile import (
    ParamsFileError,
    check_command_line,
    parse_overrides,
    read_params,
    scalar,
)
from selfstab_ros.supervisor import params as supervisor_params

SUPERVISOR = 'selfstab_ros.ros.supervisor_node'


def write(tmp_path, body, name='p.yaml'):
    path = tmp_path / name
    path.write_text('/**:\n  ros__parameters:\n' + ''.join(f'    {line}\n' for line in body))
    return path


@pytest.mark.parametrize('text, plain, value', [
    ('N', True, False), ('y', True, True), ('on', True, True), ('Off', True, False),
    ('N', False, 'N'), ('10', True, 10), ('10.0', True, 10.0), ('-3', True, -3),
    ('1e-3', True, 0.001), ('E', True, 'E'), ('.inf', True, float('inf')), ('', True, ''),
])
def test_scalars_are_typed_like_rcl(text, plain, value):
    assert scalar(text, plain) == value and type(scalar(text, plain)) is type(value)


def test_reads_nested_parameters_flat(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    rate_hz: 10.0\n    actions: [\'N\', "S"]\n'
                    '    commands:\n      E: {linear: {x: 0.5}}\n'
                    'other:\n  ros__parameters:\n    rate_hz: 1.0\n'
                    '/robot/supervisor:\n  ros__parameters:\n    strategy: field\n')
    params = read_params(path, 'supervisor', supervisor_params.kinds())
    assert params == {'rate_hz': 10.0, 'actions': ['N', 'S'], 'commands.E.linear.x': 0.5,
                      'strategy': 'field'}
    assert read_params(path)['rate_hz'] == 1.0


@pytest.mark.parametrize('body, message', [
    (['actions: [E, W, N, S]'], 'actions[2] (line 3): unquoted N is read by ROS as the '
                                'boolean false'),
    (['actions: [yes, no]'], 'actions[0] (line 3): unquoted yes'),
    (['strategy: on'], 'strategy (line 3): unquoted on is read by ROS as the boolean true'),
    (['rate_hz: 10'], 'rate_hz (line 3): 10 is an integer; the parameter is a double: write '
                      '10.0'),
    (['learning: "true"'], "learning (line 3): 'true' is a string; the parameter is a bool"),
    (['safe_low: [0, 1.5]'], 'safe_low (line 3): a list of doubles needs a decimal point'),
    (['state_fields: [a, 1]'], 'state_fields (line 3): a list must hold one type'),
    (['commands:', '  E:', '    linear: {x: 1}'], 'commands.E.linear.x (line 5): 1 is an '
                                                  'integer'),
])
def test_mistyped_values_name_file_key_and_line(tmp_path, body, message):
    path = write(tmp_path, body)
    with pytest.raises(ParamsFileError) as err:
        read_params(path, 'supervisor', supervisor_params.kinds())
    assert str(err.value).startswith(f'{path}: ') and message in str(err.value)
    assert '\n' not in str(err.value)


@pytest.mark.parametrize('text, message', [
    ('a: [1\n', 'line 2, column 1: not valid YAML'),
    ('- 1\n- 2\n', 'a params file is a mapping of node names'),
    ('', 'the params file is empty'),
    ('/**:\n  rate_hz: 1.0\n', '/** (line 1): has no ros__parameters key'),
    ('/**: 3\n', '/** (line 1): must be a mapping holding ros__parameters'),
])
def test_malformed_files(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ParamsFileError, match='bad.yaml: .*' + message.replace('*', r'\*')
                       .replace('(', r'\(').replace(')', r'\)').replace('[', r'\[')):
        read_params(path, 'supervisor')


def test_other_nodes_sections_are_not_typed_by_the_supervisor_schema(tmp_path):
    path = tmp_path / 'stack.yaml'
    path.write_text('sim_bridge:\n  ros__parameters:\n    rate_hz: 10\n'
                    'supervisor:\n  ros__parameters:\n    rate_hz: 10.0\n')
    assert read_params(path, 'supervisor', supervisor_params.kinds()) == {'rate_hz': 10.0}
    path.write_text('sim_bridge:\n  ros__parameters:\n    actions: [E, N]\n')
    with pytest.raises(ParamsFileError, match=r'actions\[1\] \(line 3\): unquoted N'):
        read_params(path, 'supervisor', supervisor_params.kinds())  # rcl refuses the whole file


def test_shipped_params_files_pass():
    for path in ('config/supervisor_grid.yaml', 'config/supervisor_lander.yaml'):
        assert check_command_line(['--ros-args', '--params-file', path], 'supervisor',
                                  supervisor_params.kinds()) == ''


def test_supervisor_executable_exits_2_with_one_line(tmp_path):
    path = write(tmp_path, ['actions: [E, W, N, S]'])
    proc = subprocess.run([sys.executable, '-m', SUPERVISOR, '--ros-args',
                           '--params-file', str(path)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f'supervisor: {path}: actions[2] (line 3): unquoted N is '
                                   'read by ROS as the boolean false (rcl reads '
                                   "y/n/yes/no/on/off/true/false as booleans); quote it: 'N'")


@pytest.mark.parametrize('rule, value', [
    ('n:=3', 3), ('n:=0x10', 16), ('n:=010', 8), ('n:=+5', 5), ('n:=3.0', 3.0), ('n:=1e3', 1000.0),
    ('n:=.inf', float('inf')), ('n:=yes', True), ('n:=Off', False), ('n:=abc', 'abc'),
    ("n:='5'", '5'), ('n:=1_000', '1_000'), ('n:=hello world', 'hello world'),
    ('n:=0x1p3', 8.0), ('n:=[1, 2]', [1, 2]), ("n:=['N', 'S']", ['N', 'S']), ('n:=~', '~'),
])
def test_overrides_are_typed_as_rcl_types_them(rule, value):
    # each pair checked against rclpy 7 (Jazzy): Node._parameter_overrides after rclpy.init
    (got,) = parse_overrides(['--ros-args', '-p', rule]).values()
    assert got == value and type(got) is type(value)


def test_overrides_come_from_every_ros_args_section_and_keep_the_node_name():
    argv = ['prog', '--ros-args', '-p', 'a:=1', '--param', 'sup:b:=x', '--', '-p', 'c:=2',
            '--ros-args', '-p', 'a:=4']
    assert parse_overrides(argv) == {'a': 4, 'sup:b': 'x'}
    assert parse_overrides(['-p', 'a:=1']) == {'a': 1}  # ROS arguments alone


@pytest.mark.parametrize('rule, message', [
    ('nudge_period:=abc', "-p nudge_period: 'abc' is a string; the parameter is an integer"),
    ('rate_hz:=10', '-p rate_hz: 10 is an integer; the parameter is a double: write 10.0'),
    ('actions:=[N, S]', '-p actions[0]: unquoted N is read by ROS as the boolean false'),
    ('actions:=N', "-p actions: 'N' is one value; the parameter is a list (string_array)"),
    ('rate_hz:=[1.0]', '-p rate_hz: a list; the parameter is a double'),
    ('commands.E.linear.x:=1', '-p commands.E.linear.x: 1 is an integer'),
    ('x:=[1, 2.5]', '-p x: a list of doubles needs a decimal point'),
    ('x:={a: 1}', '-p x:={a: 1}: the value must be a scalar or a list'),
    ('x:=', '-p x:=: the value must be a scalar or a list'),
    ('x', "-p 'x': a parameter rule is name:=value"),
])
def test_a_bad_override_is_one_line_naming_the_parameter(rule, message):
    with pytest.raises(ParamsFileError) as err:
        parse_overrides(['-p', rule], supervisor_params.kinds())
    assert str(err.value).startswith(message) and '\n' not in str(err.value), str(err.value)


#: -p values and what rcl makes of each (checked against rclpy itself below)
OVERRIDE_VALUES = ['10', '10.0', 'true', 'yes', 'N', "'N'", '[1, 2]', '[a, b]', '.inf', '0x1F',
                   '010', '1e3', '"10"', 'hello world', '-5', '+3', '1_000', '~', 'null', 'on',
                   'nan', 'yEs', '0o7', '- 1']


def test_overrides_are_typed_exactly_as_rcl_types_p_values():
    """The shared -p parser against rcl's own typing of the same command-line rules."""
    import rclpy
    from rclpy.node import Node

    from selfstab_ros.paramsfile import parse_override
    for text in OVERRIDE_VALUES:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, args=['--ros-args', '-p', f'x:={text}'])
        try:
            node = Node('probe', context=ctx)
            theirs = node._parameter_overrides['x'].value
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
        name, ours = parse_override(f'x:={text}')
        assert name == 'x'
        if isinstance(theirs, float) and theirs != theirs:
            assert ours != ours, text
        else:
            assert ours == theirs and type(ours) is type(theirs), (text, ours, theirs)


@pytest.mark.parametrize('text, message', [
    ('stratgy:=field', "-p stratgy: unknown parameter 'stratgy'"),
    ('rate_hz:=10', '-p rate_hz: 10 is an integer; the parameter is a double: write 10.0'),
    ('actions:=[N, S]', '-p actions[0]: unquoted N is read by ROS as the boolean false'),
    ('enabled:=maybe', "-p enabled: 'maybe' is a string; the parameter is a bool"),
    ('trigger', "-p 'trigger': a parameter rule is name:=value"),
    ('safe_low:=[1.0, 2]', '-p safe_low: a list of doubles needs a decimal point'),
    ('commands.E.linear.x:=1', '-p commands.E.linear.x: 1 is an integer; the parameter is '
                               'a double'),
    ('safe_low:=[]', '-p safe_low:=[]: an empty list has no type'),
])
def test_an_offline_override_is_one_line_naming_the_parameter(text, message):
    from selfstab_ros.paramsfile import parse_override
    with pytest.raises(ParamsFileError) as info:
        parse_override(text, supervisor_params.kinds())
    assert str(info.value).startswith(message) and '\n' not in str(info.value)


def test_overrides_in_order_and_for_one_node():
    from selfstab_ros.paramsfile import overrides_of
    kinds = supervisor_params.kinds()
    assert overrides_of(['strategy:=field', 'rate_hz:=2.0', 'strategy:=greedy',
                            "actions:=['N', 'S']", 'commands.N:=3', 'use_sim_time:=true',
                            'supervisor:nudge_period:=3', 'other:nudge_period:=9'],
                           kinds, 'supervisor') == {
        'strategy': 'greedy', 'rate_hz': 2.0, 'actions': ['N', 'S'], 'commands.N': 3,
        'use_sim_time': True, 'nudge_period': 3}
