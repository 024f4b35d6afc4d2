"""The fleet benchmark: its params files, a short real point, and its CSV and figure."""
from __future__ import annotations

import argparse
import csv

import yaml

from selfstab_ros.benchmarks import fleet as bench
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.testing import maze_like_model


def test_generated_params_file_is_a_fleet_of_bench_supervisors(tmp_path):
    text = bench.fleet_yaml(tmp_path / 'grid.npz', ['f2_0', 'f2_1'], 'events')
    doc = yaml.safe_load(text)
    assert doc['fleet']['ros__parameters'] == {'robots': ['f2_0', 'f2_1'],
                                               'fleet_executor': 'events'}
    path = tmp_path / 'fleet.yaml'
    path.write_text(text)
    p, _ = supervisor_params.load_params_file(path)
    assert p.trigger == 'state' and p.qos['state'].depth == bench.DEPTH


def test_a_short_fleet_point_answers_every_state_and_reports(tmp_path, png_size, table):
    """Two robots in a fleet process, 1 s at 50 Hz: every state answered, the files written."""
    model = maze_like_model(tmp_path / 'grid.npz')
    args = argparse.Namespace(executor='events', robots_per_shard=1, rate=50.0, seconds=1.0)
    point = bench.measure_point('fleet', 2, args, model, tmp_path)
    assert point.sent == 100 and point.answered == 100, point
    assert point.generator_shards == 2
    assert 0 < point.p50_ms <= point.p99_ms <= point.max_ms
    assert point.cpu_total_pct > 0 and point.cpu_per_robot_pct == point.cpu_total_pct / 2
    assert point.cpu_us_per_state > 0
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
    names = [f.name for f in bench.fields(bench.Point)][:-1]
    values = ['fleet', '10', '50.0', '10.0', '5000', '5000', '1.6', '6.2', '9.0', '0.0016',
              '0.98', '9.8', '1', '8.0', '0.004', '3.1']
    path.write_text(','.join(names) + '\n' + ','.join(values) + '\n')
    (point,) = bench.read_csv(path)
    assert point.robots == 10 and point.cpu_us_per_state != point.cpu_us_per_state  # NaN


def test_the_message_path_mode_turns_the_fast_path_off(tmp_path):
    for fast_path in ('auto', 'disabled'):
        path = tmp_path / f'{fast_path}.yaml'
        path.write_text(bench.fleet_yaml(tmp_path / 'grid.npz', ['m0'], 'events', fast_path))
        p, _ = supervisor_params.load_params_file(path)
        assert p.fast_path == fast_path
    assert 'fleet_msg' in bench.MODES
