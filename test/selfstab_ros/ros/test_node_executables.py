"""Every node executable as ``ros2 run`` starts it: ``--help`` and refused ``-p`` rules.

Each process runs the module as ``__main__`` with ``rclpy.init`` replaced by a function that
exits 3 at once, so a process that would create a DDS participant says so instead of joining
the graph; ``test_the_probe_sees_a_node_start`` shows the probe works. The last test starts a
real supervisor with a correct override to show that the check refuses only what is wrong.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient

from selfstab_ros.ros.fleet import FLEET_PARAMETERS, Fleet
from selfstab_ros.ros.recorder import PARAMETERS as RECORDER_PARAMETERS
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.testing import RosHarness, start_node_process, stop_process
from sim_bridge import bridge_params, diffdrive_node, holonomic_node, policies

ROOT = Path(__file__).resolve().parents[3]

#: module -> (node name, the parameters its --help must list, a parameter and a mistyped value)
EXECUTABLES = {
    'selfstab_ros.ros.supervisor_node': ('supervisor', supervisor_params.PARAMETERS,
                                         'nudge_period:=abc'),
    'selfstab_ros.ros.fleet': ('fleet', FLEET_PARAMETERS + supervisor_params.PARAMETERS,
                               'fleet_executor:=3'),
    'selfstab_ros.ros.recorder': ('recorder', RECORDER_PARAMETERS, 'chunk_size:=1.5'),
    'sim_bridge.bridge_node': ('sim_bridge', bridge_params.PARAMETERS, 'lockstep:=maybe'),
    'sim_bridge.policy_node': ('policy', policies.PARAMETERS, 'seed:=1.0'),
    'sim_bridge.holonomic_node': ('holonomic_base', holonomic_node.BASE_PARAMETERS,
                                  'rate_hz:=20'),
    'sim_bridge.diffdrive_node': ('diffdrive_base', diffdrive_node.BASE_PARAMETERS,
                                  'rate_hz:=20'),
}

_PROBE = ('import os, runpy, sys\n'
          'import rclpy\n'
          'def init(*args, **kwargs):\n'
          '    sys.stderr.write("rclpy.init called\\n")\n'
          '    sys.stderr.flush()\n'
          '    os._exit(3)\n'
          'rclpy.init = init\n'
          'module = sys.argv.pop(1)\n'
          'runpy.run_module(module, run_name="__main__", alter_sys=True)\n')


def run(module: str, *args: str) -> subprocess.CompletedProcess[str]:
    """Run ``python -m module ARGS`` with rclpy.init replaced (exits 3 when called)."""
    return subprocess.run([sys.executable, '-c', _PROBE, module, *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT, env=dict(os.environ))


@pytest.mark.parametrize('module', sorted(EXECUTABLES))
def test_help_prints_usage_and_every_parameter_without_starting_rclpy(module):
    name, specs, _ = EXECUTABLES[module]
    done = run(module, '--help')
    assert done.returncode == 0, done.stderr
    assert done.stderr == ''
    out = done.stdout
    assert out.startswith(f'usage: ros2 run selfstab_ros {name} [--help] [--ros-args')
    missing = [s.name for s in specs if f'| `{s.name}` |' not in out]
    assert not missing, missing


@pytest.mark.parametrize('module', sorted(EXECUTABLES))
def test_a_mistyped_or_unknown_override_exits_2_naming_the_parameter(module):
    name, _, mistyped = EXECUTABLES[module]
    parameter = mistyped.split(':=')[0]
    for rule, says in ((mistyped, f'{name}: -p {parameter}: '),
                       ('no_such_parameter:=1', f'{name}: -p no_such_parameter: {name} has no '
                                                'parameter no_such_parameter')):
        done = run(module, '--ros-args', '-p', rule)
        lines = done.stderr.splitlines()
        assert done.returncode == 2 and len(lines) == 1, (rule, done.returncode, done.stderr)
        assert lines[0].startswith(says), lines


def test_a_mistyped_override_beside_a_params_file_is_refused_not_ignored():
    # rcl keeps the file's value when a rule's type differs from it: the node would run on 1
    done = run('selfstab_ros.ros.supervisor_node', '--ros-args', '--params-file',
               'config/supervisor_grid.yaml', '-p', 'nudge_period:=abc')
    assert done.returncode == 2, done.stderr
    assert done.stderr == ("supervisor: -p nudge_period: 'abc' is a string; the parameter is "
                           'an integer\n')


def test_an_unknown_argument_exits_2_with_one_line():
    done = run('selfstab_ros.ros.recorder', '--frobnicate')
    assert done.returncode == 2 and done.stderr.startswith(
        'recorder: unrecognized arguments: --frobnicate') and done.stderr.count('\n') == 1


def test_the_probe_sees_a_node_start():
    done = run('selfstab_ros.ros.recorder', '--ros-args', '-p', 'chunk_size:=4096')
    assert done.returncode == 3 and done.stderr == 'rclpy.init called\n', done.stderr


def test_supervisor_help_takes_under_two_seconds_of_cpu():
    """The process's own CPU time: the wall clock on a loaded CI machine says little."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = time.monotonic()
    done = subprocess.run([sys.executable, '-m', 'selfstab_ros.ros.supervisor_node', '--help'],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    wall = time.monotonic() - began
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    assert done.returncode == 0 and '| `nudge_period` |' in done.stdout
    assert cpu < 2.0, (cpu, wall)


def test_the_fleet_declares_the_parameters_its_help_lists():
    ros = RosHarness()
    fleet = Fleet(context=ros.context, robots=['r0'])
    try:
        described = fleet.node.describe_parameters([s.name for s in FLEET_PARAMETERS])
        declared = {d.name: (d.description, d.read_only) for d in described}
        values = {s.name: fleet.node.get_parameter(s.name).value for s in FLEET_PARAMETERS}
    finally:
        fleet.destroy_node()
        ros.close()
    assert declared == {s.name: (s.description, s.read_only) for s in FLEET_PARAMETERS}
    assert values == {'robots': ['r0'], 'fleet_executor': 'events', 'fleet_diagnostics': 'batched'}


def test_a_correct_override_beside_a_params_file_reaches_the_running_supervisor(tmp_path):
    proc = start_node_process('selfstab_ros.ros.supervisor_node', [
        '--params-file', str(ROOT / 'config' / 'supervisor_grid.yaml'), '-p', 'nudge_period:=3',
        '-p', 'autostart:=false', '-r', '__ns:=/override_check'], tmp_path / 'supervisor.log',
        cwd=ROOT)
    ros = RosHarness()
    try:
        client = AsyncParameterClient(ros.add(Node('override_client', context=ros.context)),
                                      '/override_check/supervisor')
        ros.spin_until(client.services_are_ready, timeout=60, what='parameter services')
        future = client.get_parameters(['nudge_period', 'strategy'])
        ros.spin_until(future.done, what='the parameter service to answer')
        values = [v.integer_value or v.string_value for v in future.result().values]
    finally:
        ros.close()
        code = stop_process(proc)
    assert values == [3, 'field']  # the rule's value, and the file's where no rule is given
    assert code == 0, (tmp_path / 'supervisor.log').read_text()
