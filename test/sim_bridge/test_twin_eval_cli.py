"""``python -m sim_bridge.twin_eval``: a bad value is one line and exit 2, before any work."""
from __future__ import annotations

import pytest

from sim_bridge import twin_eval


@pytest.mark.parametrize(('argv', 'says'), [
    (['--strategies', 'greedy', 'nope'], "argument --strategies: invalid choice: 'nope'"),
    (['--strategies'], 'argument --strategies: expected at least one argument'),
    (['--episodes', '0'], 'argument --episodes: must be at least 1, got 0'),
    (['--factors'], 'unrecognized arguments: --factors'),
])
def test_bad_values_exit_2_before_any_work(argv, says, tmp_path, capsys):
    out = tmp_path / 'out'
    with pytest.raises(SystemExit) as stop:
        twin_eval.main([*argv, '--out', str(out)])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('python -m sim_bridge.twin_eval: error: '), err
    assert says in err[0], err
    assert not out.exists()
