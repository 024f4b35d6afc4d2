import numpy as np

from selfstab_ros.cli import main
from selfstab_ros.worlds.maze import MOVES, maze_safety_model


def write_model(path, actions_seen):
    moves = np.array(MOVES, dtype=float)
    m = maze_safety_model()
    for a, name in enumerate('NSEW'):
        if name in actions_seen:
            m.omega.record_many(np.full(5, a), np.repeat(moves[a:a + 1], 5, axis=0))
    m.visited.add_many(np.array([(r, c) for r in range(6, 16) for c in range(6, 16)], float))
    return m.save(path)


def test_cli_exit_codes_and_report(tmp_path, capsys):
    good = write_model(tmp_path / 'good.npz', 'NSEW')
    assert main(['check', str(good)]) == 0
    assert 'HOLDS' in capsys.readouterr().out
    assert main(['check', str(good), '--layout', 'walls']) == 0
    bad = write_model(tmp_path / 'bad.npz', 'NSE')
    assert main(['check', str(bad)]) == 1
    # Without W nothing east of the safe square (columns 16..20, all 20 rows) gets back.
    assert 'unrecoverable: 100' in capsys.readouterr().out
    (tmp_path / 'junk.npz').write_bytes(b'junk')
    assert main(['check', str(tmp_path / 'junk.npz')]) == 2
    assert 'corrupt' in capsys.readouterr().err
