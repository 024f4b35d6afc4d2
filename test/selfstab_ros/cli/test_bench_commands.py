"""The bench core, supervisor and fleet commands: short real runs through their ``main``s.

Each run is the smallest the options allow, so the tables are checked for shape and for what
must hold whatever the load (every state answered, the files written), never for timings.
"""
from __future__ import annotations

import csv
import json
import math
import re

import pytest

from selfstab_ros.benchmarks import core_decision, fleet
from selfstab_ros.cli import bench_core, bench_fleet, bench_supervisor


def _rows(text: str, first: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip('|').split('|')]
            for line in text.splitlines() if line.startswith(f'| {first}')]


def test_bench_core_prints_both_tables_and_writes_the_csv_and_figure(tmp_path, capsys):
    assert bench_core.main(['--sizes', '100', '--queries', '5', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith('Fixed cost per decision in us')
    overhead = _rows(out, '2-D grid | greedy') + _rows(out, '8-D | lookahead')
    assert len(overhead) == 2 and all(len(r) == 7 for r in overhead)
    decisions = [r for r in _rows(out, '') if len(r) == 9 and r[1] == '1e+02']
    assert [r[0] for r in decisions] == ['8-D, Psi on trajectories',
                                         '8-D, Psi uniform (worst case)', '2-D grid']
    assert f'wrote {tmp_path / "core_decision.csv"} and {tmp_path / "core_decision.png"}' in out
    assert 'target at' not in out  # only |Psi| = 10^6 has a target
    with open(tmp_path / 'core_decision.csv', encoding='utf-8') as f:
        rows = list(csv.DictReader(f))
    assert [r['psi'] for r in rows] == ['100'] * 3
    assert all(float(r['kd_median_us']) > 0 for r in rows)
    assert (tmp_path / 'core_decision.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_overhead_only_stops_after_the_fixed_cost_table(tmp_path, capsys):
    assert bench_core.main(['--overhead-only', '--queries', '5', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert len(_rows(out, '2-D grid |')) == 2 and len(_rows(out, '8-D |')) == 2
    assert 'KD-tree' not in out and not list(tmp_path.iterdir())


def test_the_targets_at_a_million_visited_states():
    row = dict(states='2-D grid', psi=10**6, kd_median_us=20.0, speedup=500.0,
               approx_median_us=150.0, approx_speedup=300.0)
    assert core_decision.target_lines([row, {**row, 'psi': 10**5}]) == [
        'target at |Psi| = 10^6 (median < 100 us, >= 100x linear), exact, 2-D grid: met',
        'target at |Psi| = 10^6 (median < 100 us, >= 100x linear), eps=0.5, 2-D grid: NOT met']


def test_bench_supervisor_cross_process_answers_every_state(capsys):
    """The relay and the supervisor each in a child process, 300 states at 100 Hz; --json puts
    the results alone on stdout, the tables on stderr."""
    assert bench_supervisor.main(['--rates', '100', '--seconds', '0.1', '--rounds', '1',
                                  '--placements', 'cross', '--scenarios', 'safe',
                                  '--executors', 'single_threaded', '--no-handler',
                                  '--json']) == 0
    captured = capsys.readouterr()
    assert 'discovery LOCALHOST' in captured.err and 'state callback cost' not in captured.err
    table = _rows(captured.err, 'relay') + _rows(captured.err, 'supervisor')
    assert [(r[0], r[2], r[-1]) for r in table] == [
        ('relay', 'cross process, SingleThreadedExecutor', '300/300'),
        ('supervisor', 'cross process, SingleThreadedExecutor', '300/300')]
    doc = json.loads(captured.out)
    assert doc['handler'] == [] and [r['received'] for r in doc['latency']] == [300, 300]


def test_bench_fleet_relay_mode_answers_every_state_and_writes_csv(tmp_path, capsys):
    """The relays' child and a load shard, one robot for 1 s at 50 Hz."""
    path = tmp_path / 'fleet.csv'
    assert bench_fleet.main(['--robots', '1', '--modes', 'relay', '--seconds', '1',
                             '--csv', str(path)]) == 0
    out = capsys.readouterr().out
    (row,) = _rows(out, 'relay | 1 |')
    assert row[12] == '50/50', out
    # the host's speed beside the figures: a measured, positive reference time, twice
    speeds = re.search(r'sum\(range\(1000\)\)\) took ([0-9.]+) us at the start, ([0-9.]+) us', out)
    assert speeds is not None, out
    assert all(float(v) > 0 for v in speeds.groups())
    (point,) = fleet.read_csv(path)
    assert point.mode == 'relay' and point.answered == 50 and not math.isnan(point.p50_ms)


def test_bench_fleet_from_csv_prints_and_draws_without_measuring(tmp_path, capsys):
    point = fleet.Point('fleet', 10, 50.0, 10.0, 5000, 5000, 1.6, 6.2, 9.0, 0.0016, 0.98, 9.8,
                        1, 8.0, 0.004, 3.1, 196.0)
    fleet.write_csv([point], tmp_path / 'points.csv')
    assert bench_fleet.main(['--from-csv', str(tmp_path / 'points.csv'),
                             '--png', str(tmp_path / 'points.png')]) == 0
    assert capsys.readouterr().out == fleet.table([point]) + '\n'
    assert (tmp_path / 'points.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('main', [bench_core.main, bench_supervisor.main, bench_fleet.main])
def test_a_bad_option_exits_2(main, capsys):
    with pytest.raises(SystemExit) as exc:
        main(['--no-such-option'])
    assert exc.value.code == 2 and 'unrecognized arguments' in capsys.readouterr().err
