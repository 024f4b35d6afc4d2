import csv

from selfstab_ros.cli.experiment_strategies import main


def test_quick_run_shows_field_recovering_where_greedy_stalls(tmp_path, capsys, png_size, table):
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
    with open(tmp_path / 'recoveries.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert all(int(r['steps']) >= int(r['optimum']) for r in rows if r['outcome'] == 'recovered')
    # summary.csv (the bars of the figure) is the arithmetic of recoveries.csv, and the printed
    # table shows the same figures.
    printed = {r[1]: r for r in table(out)[1:]}
    assert set(printed) == set(summary) == {'field', 'greedy'}
    for strategy, s in summary.items():
        mine = [r for r in rows if r['strategy'] == strategy]
        recovered = [r for r in mine if r['outcome'] == 'recovered']
        assert int(s['starts']) == len(mine) > 0
        assert float(s['recovered_pct']) == 100.0 * len(recovered) / len(mine)
        assert float(s['stalled_pct']) == 100.0 * sum(
            r['outcome'] == 'stalled' for r in mine) / len(mine)
        assert printed[strategy][2:5] == [s['starts'], f"{float(s['recovered_pct']):.1f}%",
                                          f"{float(s['stalled_pct']):.1f}%"]
    # One slip, two bars, drawn at 6 x 3.5 in and 110 dpi.
    assert png_size(tmp_path / 'recovery_by_strategy.png') == (660, 385)
