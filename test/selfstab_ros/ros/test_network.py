"""One rule for this package's own DDS domain: loopback, a safe domain, chosen in one place."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from selfstab_ros.ros import network
from selfstab_ros.ros.network import DomainError, check_domain, confine, pid_domain

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize('value', [0, 101, '42', ' 7 '])
def test_a_safe_domain_is_taken(value):
    assert check_domain(value) == int(str(value))


@pytest.mark.parametrize('value, words', [
    (102, 'outside 0..101'), (197, 'ephemeral port range'), (-1, 'outside'),
    ('x', 'not an integer'), ('', 'not an integer'), (232, 'outside')])
def test_an_unsafe_or_bad_domain_is_refused_with_the_reason(value, words):
    with pytest.raises(DomainError, match=words):
        check_domain(value, 'SOMEWHERE')


def test_pid_domains_stay_in_10_to_99():
    assert {pid_domain(p) for p in range(1000)} == set(range(10, 100))


def test_confine_takes_explicit_then_env_in_order_then_the_pid(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_DOMAIN_ID', '1')
    monkeypatch.setenv('A_DOMAIN', '11')
    monkeypatch.setenv('B_DOMAIN', '12')
    assert confine(5, env=('A_DOMAIN',)) == 5 and os.environ['ROS_DOMAIN_ID'] == '5'
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert confine(env=('A_DOMAIN', 'B_DOMAIN')) == 11
    monkeypatch.setenv('A_DOMAIN', '')
    assert confine(env=('A_DOMAIN', 'B_DOMAIN')) == 12
    assert confine(env=('UNSET_DOMAIN',)) == pid_domain()
    monkeypatch.setenv('A_DOMAIN', '197')
    monkeypatch.setenv('ROS_DOMAIN_ID', '33')
    with pytest.raises(DomainError, match='A_DOMAIN=197'):
        confine(env=('A_DOMAIN',))
    assert os.environ['ROS_DOMAIN_ID'] == '33'  # unchanged when refused


def test_the_benchmarks_stay_in_the_test_runs_domain():
    """What the benchmark commands fall back to here is this test run's domain."""
    from selfstab_ros.benchmarks import fleet, supervisor_latency
    run = os.environ['ROS_DOMAIN_ID']
    for isolate in (fleet._isolate_network, supervisor_latency._isolate_network):
        isolate()
        assert os.environ['ROS_DOMAIN_ID'] == run


@pytest.mark.parametrize('module', ['sim_bridge.demo', 'sim_bridge.parity',
                                    'sim_bridge.holonomic_example'])
def test_a_command_refuses_an_unsafe_domain_id_in_one_line(module):
    proc = subprocess.run([sys.executable, '-m', module, '--domain-id', '150'], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'ephemeral port range' in proc.stderr and 'Traceback' not in proc.stderr


def test_no_other_module_picks_a_domain_itself():
    """Domains are chosen by selfstab_ros.ros.network alone (a copy once picked 197)."""
    pattern = re.compile(r"ROS_DOMAIN_ID'\]\s*=|getpid\(\)\s*%")
    found = [str(p.relative_to(ROOT)) for d in ('selfstab_ros', 'sim_bridge')
             for p in (ROOT / d).rglob('*.py')
             if p != Path(network.__file__) and pattern.search(p.read_text())]
    assert found == []


@pytest.mark.parametrize('command', [['bench', 'fleet', '--robots', '1', '--modes', 'relay'],
                                     ['bench', 'supervisor', '--rates', '100']])
def test_a_benchmark_refuses_an_unsafe_domain_variable_in_one_line(command):
    env = {**os.environ, 'SELFSTAB_BENCH_DOMAIN_ID': '150'}
    proc = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', *command], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f'selfstab {command[0]} {command[1]}: error: SELFSTAB_BENCH_DOMAIN_ID=150 is outside '
        '0..101: '
        'on Linux its DDS ports fall in the ephemeral port range, where discovery fails now '
        'and then']


def test_the_graph_commands_take_the_users_domain_and_the_benchmarks_theirs_first(monkeypatch):
    """selfstab demo and example holonomic run where the user's ros2 CLI looks: ROS_DOMAIN_ID;
    a benchmark its own variable, then the tester's, then the user's."""
    monkeypatch.setenv('ROS_DOMAIN_ID', '37')
    assert confine(env=network.GRAPH_DOMAIN_ENV) == 37
    assert confine(7, env=network.GRAPH_DOMAIN_ENV) == 7  # --domain-id wins
    monkeypatch.setenv('ROS_DOMAIN_ID', '38')
    monkeypatch.delenv('SELFSTAB_TEST_DOMAIN_ID')
    monkeypatch.setenv('SELFSTAB_BENCH_DOMAIN_ID', '')
    assert confine(env=network.BENCH_DOMAIN_ENV) == 38
    monkeypatch.setenv('SELFSTAB_BENCH_DOMAIN_ID', '39')
    assert confine(env=network.BENCH_DOMAIN_ENV) == 39
    monkeypatch.delenv('ROS_DOMAIN_ID')
    monkeypatch.delenv('SELFSTAB_BENCH_DOMAIN_ID')
    assert confine(env=network.GRAPH_DOMAIN_ENV) == pid_domain()


def test_the_example_runs_in_the_users_domain(monkeypatch, capsys):
    from sim_bridge import holonomic_example
    ran = []
    monkeypatch.setattr(holonomic_example, 'run_example', lambda *a, **k: ran.append(a))
    monkeypatch.setenv('ROS_DOMAIN_ID', '41')
    assert holonomic_example.main([]) == 0 and ran
    assert 'ROS_DOMAIN_ID=41' in capsys.readouterr().out
