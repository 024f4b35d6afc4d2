from selfstab_ros.benchmarks import planner as bench
from selfstab_ros.cli import bench_planner


def test_quick_bench_times_both_strategies_on_local_data(capsys):
    assert bench_planner.main(['--quick', '--queries', '30']) == 0
    out = capsys.readouterr().out
    assert '| lookahead |' in out and '| plan (eps 0) |' in out and '| plan (eps 1) |' in out
    assert '| plan refit 1 (eps 1) |' in out and '| plan + nominal (eps 1) |' in out
    assert '| plan + policy model (eps 1) |' in out
    assert '| shield, lander (150 steps, keep_nominal, shipped) |' in out
    assert '| shield, lander (150 steps, no keep_nominal) |' in out
    assert '| plan-mi, lander |' in out


def test_lander_like_store_has_state_dependent_effects(capsys):
    model, store = bench.lander_like(5000, seed=3)
    assert len(store) == 5000 and store.dim == bench.DIM
    # the planner finds local data for every query the bench makes (no lookahead fallback)
    rows = bench.run(5000, 20, 3, 3)
    assert [r['sequences'] for r in rows] == [4, 64, 64, 64, 64, 64]
    assert all(r['p50_ms'] > 0 for r in rows)
    assert 'fell back' not in capsys.readouterr().err
