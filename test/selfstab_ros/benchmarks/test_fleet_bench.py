"""The fleet benchmark: its params files, a short real point, and its CSV and figure."""
from __future__ import annotations

import csv
import os

import pytest
import yaml

from selfstab_ros.benchmarks import fleet as bench
from selfstab_ros.benchmarks import fleet_profile, fleet_report
from selfstab_ros.benchmarks.fleet_load import Load, measure_point
from selfstab_ros.benchmarks.fleet_processes import DEPTH, cpu_seconds, fleet_yaml
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.testing import maze_like_model


def cpu_in_whole_ticks(point: bench.Point) -> None:
    """The CPU a point measured is whole clock ticks of /proc, none or more, on any host.

    How many depends on the host: a 1 s point of two robots can take less than one tick
    (10 ms) of a fast core, so zero is a measurement too; test_cpu_seconds_* shows the
    reading counts CPU.
    """
    tick = os.sysconf('SC_CLK_TCK')
    ticks = point.cpu_us_per_state * point.answered / 1e6 * tick
    assert ticks >= 0 and abs(ticks - round(ticks)) < 1e-6, point


def test_cpu_seconds_reads_the_cpu_a_process_used():
    """A child that spins until its own CPU clock says 0.3 s: /proc says at least that."""
    import subprocess
    import sys
    code = ('import sys, time\nwhile time.process_time() < 0.3:\n    pass\n'
            'print("spun", flush=True)\nsys.stdin.read()\n')
    child = subprocess.Popen([sys.executable, '-c', code], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline() == 'spun\n'
        used = cpu_seconds([child.pid])
    finally:
        child.communicate('')
    tick = 1.0 / os.sysconf('SC_CLK_TCK')
    assert 0.3 - tick <= used < 3.0, used  # the spin, and the interpreter's start
    assert cpu_seconds([child.pid]) == 0.0  # gone: nothing to read


def test_generated_params_file_is_a_fleet_of_bench_supervisors(tmp_path):
    text = fleet_yaml(tmp_path / 'grid.npz', ['f2_0', 'f2_1'], 'events')
    doc = yaml.safe_load(text)
    assert doc['fleet']['ros__parameters'] == {'robots': ['f2_0', 'f2_1'],
                                               'fleet_executor': 'events'}
    path = tmp_path / 'fleet.yaml'
    path.write_text(text)
    p, _ = supervisor_params.load_params_file(path)
    assert p.trigger == 'state' and p.qos['state'].depth == DEPTH
    assert p.qos['state'].reliability == p.qos['cmd'].reliability == 'reliable'
    path.write_text(fleet_yaml(tmp_path / 'grid.npz', ['f2_0'], 'events', best_effort=True))
    p, _ = supervisor_params.load_params_file(path)
    assert p.qos['state'].reliability == p.qos['cmd'].reliability == 'best_effort'
    assert p.qos['state'].depth == DEPTH and p.qos['nominal'].reliability == 'reliable'


def test_a_short_fleet_point_answers_every_state_and_reports(tmp_path, png_size, table):
    """Two robots in a fleet process, 1 s at 50 Hz: every state answered, the files written."""
    model = maze_like_model(tmp_path / 'grid.npz')
    point = measure_point('fleet', 2, Load(seconds=1.0, robots_per_shard=1), model, tmp_path)
    assert point.sent == 100 and point.answered == 100, point
    assert point.generator_shards == 2
    assert 0 < point.p50_ms <= point.p99_ms <= point.max_ms
    assert point.cpu_per_robot_pct == point.cpu_total_pct / 2
    cpu_in_whole_ticks(point)
    bench.write_csv([point], tmp_path / 'fleet.csv')
    with open(tmp_path / 'fleet.csv', encoding='utf-8') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and rows[0]['mode'] == 'fleet' and rows[0]['robots'] == '2'
    # The CSV (what the figure and the table are drawn from) reads back as the measured point.
    assert bench.read_csv(tmp_path / 'fleet.csv') == [point]
    assert float(rows[0]['p99_ms']) == point.p99_ms
    bench.plot(bench.read_csv(tmp_path / 'fleet.csv'), tmp_path / 'fleet.png')
    assert png_size(tmp_path / 'fleet.png') == (1430, 440)  # three panels, 13 x 4 in at 110 dpi
    cells = table(bench.table([point]))[1]
    assert cells[:5] == ['fleet', '2', f'{point.p50_ms:.2f}', f'{point.p99_ms:.2f}',
                         f'{point.max_ms:.1f}']
    assert cells[12] == '100/100'


def test_csv_of_an_earlier_run_without_the_cost_per_state_still_reads(tmp_path):
    path = tmp_path / 'old.csv'
    names = [f.name for f in fleet_report.fields(bench.Point)][:-1]
    values = ['fleet', '10', '50.0', '10.0', '5000', '5000', '1.6', '6.2', '9.0', '0.0016',
              '0.98', '9.8', '1', '8.0', '0.004', '3.1']
    path.write_text(','.join(names) + '\n' + ','.join(values) + '\n')
    (point,) = bench.read_csv(path)
    assert point.robots == 10 and point.cpu_us_per_state != point.cpu_us_per_state  # NaN


def test_the_message_path_mode_turns_the_fast_path_off(tmp_path):
    for fast_path in ('auto', 'disabled'):
        path = tmp_path / f'{fast_path}.yaml'
        path.write_text(fleet_yaml(tmp_path / 'grid.npz', ['m0'], 'events', fast_path))
        p, _ = supervisor_params.load_params_file(path)
        assert p.fast_path == fast_path
    assert 'fleet_msg' in bench.MODES


def test_a_profile_summary_adds_a_functions_samples_across_lines(tmp_path):
    path = tmp_path / 'p.txt'
    path.write_text(
        'main (/x/pkg/a.py:3);spin (/x/ros/executors.py:41) 6\n'
        'main (/x/pkg/a.py:3);spin (/x/ros/executors.py:44);publish (/y/rclpy/publisher.py:'
        '69) 3\n'
        'main (/x/pkg/a.py:5);publish (/y/rclpy/publisher.py:70) 1\n')
    lines = fleet_profile.profile_summary(path).splitlines()
    assert lines[0].endswith('10 samples; self % | inclusive % | function')
    assert lines[1].split('|') == ['   60.0 ', '  90.0 ', ' spin (ros/executors.py)']
    assert lines[2].split('|') == ['   40.0 ', '  40.0 ', ' publish (rclpy/publisher.py)']
    assert fleet_profile.start_profile('', 'fleet', 1, 1, 1.0) is None
    assert fleet_profile.start_profile(str(tmp_path), 'relay', 1, 1, 1.0) is None


def test_the_run_domain_is_the_benchmarks_then_the_testers_own(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '1')
    monkeypatch.setenv('SELFSTAB_TEST_DOMAIN_ID', '68')
    monkeypatch.setenv('SELFSTAB_BENCH_DOMAIN_ID', '69')
    bench._isolate_network()
    assert os.environ['ROS_DOMAIN_ID'] == '69'
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    monkeypatch.delenv('SELFSTAB_BENCH_DOMAIN_ID')
    bench._isolate_network()
    assert os.environ['ROS_DOMAIN_ID'] == '68'
    monkeypatch.delenv('SELFSTAB_TEST_DOMAIN_ID')
    bench._isolate_network()
    assert 10 <= int(os.environ['ROS_DOMAIN_ID']) <= 99


@pytest.mark.parametrize('mode', ['relay_raw', 'fleet_bare', 'fleet_be'])
def test_the_cost_splitting_modes_answer_every_state(tmp_path, mode):
    """relay_raw (bytes in and out), fleet_bare (the fleet without the decision) and fleet_be
    (best-effort state and cmd, the generator subscribing to match) run."""
    model = maze_like_model(tmp_path / 'grid.npz')
    point = measure_point(mode, 2, Load(seconds=1.0, robots_per_shard=2), model, tmp_path)
    assert point.mode == mode and point.sent == 100 and point.answered == 100, point
    assert point.missed_share < 0.5
    cpu_in_whole_ticks(point)


def _stat(pid: int | str) -> list[str]:
    """The fields of ``/proc/<pid>/stat`` after the command name ([] when it is gone)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as f:
            return f.read().rsplit(')', 1)[1].split()
    except OSError:
        return []


def _running(pid: int) -> bool:
    fields = _stat(pid)
    return bool(fields) and fields[0] != 'Z'


def _children(pid: int) -> list[int]:
    """The running processes whose parent is ``pid``."""
    stats = {int(e): _stat(e) for e in os.listdir('/proc') if e.isdigit()}
    return [k for k, f in stats.items() if f and f[0] != 'Z' and int(f[1]) == pid]


def test_a_killed_benchmark_leaves_no_fleet_or_shard_running(wait_until):
    """SIGKILL of ``selfstab bench fleet`` mid-point ends its children too (a left fleet would
    answer the next run's states in the same domain and load the machine)."""
    import signal
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, '-m', 'selfstab_ros.cli', 'bench', 'fleet',
                             '--robots', '2', '--modes', 'fleet', '--seconds', '60'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: list[int] = []

    def started() -> bool:
        kids[:] = _children(proc.pid)  # the fleet process and its load shard
        return len(kids) >= 2 or proc.poll() is not None

    try:
        wait_until(started, 60, 'the fleet and its shard', poll=0.1)
        assert len(kids) >= 2, kids
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    try:
        wait_until(lambda: not any(_running(k) for k in kids), 15, 'the children ending',
                   poll=0.1)
    except AssertionError:
        pass  # named below, and killed
    left = [k for k in kids if _running(k)]
    for k in left:
        os.kill(k, signal.SIGKILL)
    assert not left


def test_fleet_calls_measures_every_part_in_child_processes():
    """``bench fleet-calls``: every part measured in each child, the table of their medians."""
    from selfstab_ros.benchmarks import fleet_calls
    said: list[str] = []
    lines = fleet_calls.compare(3, 2, 2, say=said.append)
    assert said == ['  run 1/2 (3 robots, 2 rounds)', '  run 2/2 (3 robots, 2 rounds)']
    rows = [line for line in lines if line.startswith('| ') and 'part' not in line]
    assert [r.split(' | ')[0][2:] for r in rows] == list(fleet_calls.PARTS)
    for row in rows:
        median, fastest = (float(v) for v in row.split(' | ')[1].rstrip(' |)').split(' ('))
        assert 0 < fastest <= median, row
    assert lines[-1].startswith('supervision over the bare publish: ')
