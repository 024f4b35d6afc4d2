"""A bad value exits 2 with one line on stderr, no traceback: the lander, holonomic and train
lander commands, run as processes (``python -m selfstab_ros.cli ...``)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

#: (command words and a bad value, what the one line must say); each fails before any work,
#: so nothing appears under ``{tmp}/out``.
BAD_VALUES = [
    (['experiment', 'lander', '--weights', 'sideways', '--episodes', '1', '--out', '{tmp}/out'],
     "unknown weighting 'sideways'"),
    (['experiment', 'lander-eval', '--policies', 'nobody', '--episodes', '1',
      '--out', '{tmp}/out'], "unknown policy 'nobody'"),
    (['experiment', 'lander-oracle', '--policies', 'nobody', '--episodes', '1',
      '--out', '{tmp}/out'], "unknown policy 'nobody'"),
    (['experiment', 'holonomic', '--episodes', '0', '--out', '{tmp}/out'],
     'episodes and record_episodes must be >= 1'),
    (['experiment', 'holonomic', '--shove-probability', '1.5', '--out', '{tmp}/out'],
     'shove_probability must be in [0, 1], got 1.5'),
    (['train', 'lander', '--config', '{tmp}/missing.yaml', '--out', '{tmp}/out'],
     'cannot read training config'),
    (['train', 'lander-transitions', '--envs', 'moon', '--models-dir', '{tmp}/out'],
     "unknown env 'moon'"),
]


@pytest.mark.parametrize(('args', 'says'), BAD_VALUES,
                         ids=[f'{a[1]}-{a[2]}' for a, _ in BAD_VALUES])
def test_a_bad_value_exits_2_with_one_line(args: list[str], says: str, tmp_path: Path) -> None:
    argv = [a.replace('{tmp}', str(tmp_path)) for a in args]
    run = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', *argv],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert len(lines) == 1 and 'Traceback' not in run.stderr, run.stderr
    prog = ' '.join(args[:2])
    assert lines[0].startswith(f'selfstab {prog}: ') and says in lines[0], lines
    assert not (tmp_path / 'out').exists()  # refused before anything was written
