import csv

from selfstab_ros.cli.experiment_strategies import main


def test_quick_run_shows_field_recovering_where_greedy_stalls(tmp_path, capsys):
    assert main(['--mazes', '1', '--slip', '0', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert '| 0.00 | field |' in out
    with open(tmp_path / 'summary.csv') as fh:
        summary = {row['strategy']: row for row in csv.DictReader(fh)}
    assert float(summary['field']['recovered_pct']) == 100.0
    assert float(summary['greedy']['recovered_pct']) < float(summary['field']['recovered_pct'])
    assert float(summary['greedy']['stalled_pct']) > 0
    # Field never beats the BFS optimum.
    assert float(summary['field']['steps_over_optimum']) >= 1.0
    assert (tmp_path / 'recovery_by_strategy.png').stat().st_size > 1000
    with open(tmp_path / 'recoveries.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert all(int(r['steps']) >= int(r['optimum']) for r in rows if r['outcome'] == 'recovered')
