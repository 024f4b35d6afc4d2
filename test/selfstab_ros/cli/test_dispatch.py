"""The selfstab command: fast --help, every command's module and parser, unknown commands."""
from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from selfstab_ros.cli import COMMANDS, main

#: the commands whose thin module lives in cli/ (the rest move there after the merge)
THIN = sorted(name for name, (module, _) in COMMANDS.items()
              if module.startswith('selfstab_ros.cli.'))


def test_help_lists_every_command_and_loads_no_command_module():
    code = ('import sys\nfrom selfstab_ros.cli import main\nassert main(["--help"]) == 0\n'
            'heavy = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("numpy", "rclpy", "matplotlib", "pybullet") or m.startswith("selfstab_ros.cli."))\n'
            'print("HEAVY", heavy)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert 'HEAVY []' in out, out
    for name in COMMANDS:
        assert f'  {name}' in out


@pytest.mark.parametrize('name', THIN)
def test_each_thin_command_parses_its_help(name, capsys):
    module = importlib.import_module(COMMANDS[name][0])
    with pytest.raises(SystemExit) as exc:
        module.main(['--help'])
    assert exc.value.code == 0
    assert f'usage: selfstab {name}' in capsys.readouterr().out


def test_the_dispatcher_runs_two_word_commands_and_rejects_unknown_ones(capsys):
    with pytest.raises(SystemExit) as exc:
        main(['check', 'continuous', '--help'])
    assert exc.value.code == 0 and 'usage: selfstab check continuous' in capsys.readouterr().out
    assert main(['frobnicate']) == 2
    assert "unknown command 'frobnicate'" in capsys.readouterr().err


def test_python_dash_m_runs_the_command_line():
    out = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', '--help'],
                         capture_output=True, text=True, check=True).stdout
    assert out.startswith('usage: selfstab COMMAND')
