import csv

from selfstab_ros.cli import experiment_holonomic
from selfstab_ros.experiments import holonomic


def test_quick_comparison_plan_at_least_as_good_as_lookahead(tmp_path, capsys):
    assert experiment_holonomic.main(['--quick', '--out', str(tmp_path)]) == 0
    assert '| plan |' in capsys.readouterr().out
    rows = {r['strategy']: r for r in csv.DictReader(open(tmp_path / 'holonomic.csv'))}
    assert set(rows) == set(holonomic.STRATEGIES)
    # seeded: the same episodes and shoves for every strategy
    assert all(rows[s]['episodes'] == '10' for s in rows)
    steps = {s: float(r['outside_per_episode_diff']) for s, r in rows.items()}
    assert steps['plan'] <= steps['lookahead']
    assert float(rows['plan']['nudges']) > 0


def test_patrol_heads_for_its_waypoint():
    import numpy as np
    patrol = holonomic.Patrol(3)
    patrol.goal = np.array([0.5, 0.0])
    assert holonomic.ACTIONS[patrol(np.array([0.0, 0.0, 0.0, 0.0]))] == 'east'
    assert holonomic.ACTIONS[patrol(np.array([0.5, 0.9, 0.0, 0.0]))] == 'south'
