"""The selfstab command's dispatcher: fast --help, --version, groups, unknown names, a closed
stdout, and the composition root's string names of sim_bridge."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import selfstab_ros
from selfstab_ros.cli import COMMANDS, PACKAGE_COMMANDS, PLUGINS, SIM_BRIDGE_COMMANDS, main

ROOT = Path(__file__).resolve().parents[3]


def test_help_lists_every_command_and_loads_no_command_module():
    code = ('import sys\nfrom selfstab_ros.cli import main\nassert main(["--help"]) == 0\n'
            'heavy = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("numpy", "rclpy", "matplotlib", "pybullet") or m.startswith("selfstab_ros.cli."))\n'
            'print("HEAVY", heavy)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert 'HEAVY []' in out, out
    for name in [*COMMANDS, 'bench all']:
        assert f'  {name}  ' in out


def test_python_dash_m_runs_the_command_line_and_says_its_version():
    run = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', '--version'],
                         capture_output=True, text=True, check=True)
    assert run.stdout == f'selfstab {selfstab_ros.__version__}\n'
    package_xml = (ROOT / 'package.xml').read_text(encoding='utf-8')
    assert f'<version>{selfstab_ros.__version__}</version>' in package_xml


@pytest.mark.parametrize('group, noun, names', [
    ('experiment', 'experiment', ['maze', 'lander', 'holonomic']),
    ('bench', 'benchmark', ['core', 'fleet-calls', 'sim', 'all']),
    ('train', 'training', ['maze', 'lander-transitions']),
    ('example', 'example', ['holonomic']),
])
def test_a_group_without_a_subcommand_names_its_subcommands(group, noun, names, capsys):
    assert main([group]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f'selfstab {group}: error: which {noun}? choose from ')
    assert all(n in line for n in names)
    assert main([group, '--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith(f'usage: selfstab {group} ')
    assert all(f'\n  {n} ' in out for n in names)


def test_an_unknown_benchmark_is_refused_naming_the_choices_and_runs_nothing(capsys):
    assert main(['bench', 'nosuchthing']) == 2
    captured = capsys.readouterr()
    assert captured.out == ''  # no benchmark ran
    assert captured.err == ("selfstab bench: error: unknown benchmark 'nosuchthing'; choose "
                            'from core, supervisor, recorder, learn, fleet, fleet-calls, '
                            'planner, sim, all\n')


def test_unknown_commands_are_one_line(capsys):
    assert main(['frobnicate']) == 2
    assert capsys.readouterr().err == ("selfstab: error: unknown command 'frobnicate'; "
                                       "'selfstab --help' lists them\n")


def test_two_word_commands_run_their_module(capsys):
    with pytest.raises(SystemExit) as exc:
        main(['check', 'continuous', '--help'])
    assert exc.value.code == 0 and 'usage: selfstab check continuous' in capsys.readouterr().out


def test_bench_all_has_its_own_help(capsys):
    assert main(['bench', 'all', '--help']) == 0
    assert capsys.readouterr().out.startswith('usage: selfstab bench all [ARGS...]')


def test_a_closed_stdout_ends_quietly(tmp_path):
    """``selfstab COMMAND | head -1``: the reader goes away, the command ends without a word."""
    script = ('import subprocess, sys\n'
              'p = subprocess.Popen([sys.executable, "-m", "selfstab_ros.cli", "--help"], '
              'stdout=subprocess.PIPE, stderr=subprocess.PIPE)\n'
              'p.stdout.close()\n'
              'err = p.stderr.read()\n'
              'print(p.wait(), repr(err))\n')
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.strip() == "0 b''", out


def test_a_closed_stdout_while_printing_much_ends_quietly(tmp_path):
    from selfstab_ros.testing.synthetic import write_grid_run
    log = write_grid_run(tmp_path / 'g.mcap', seconds=2)
    done = subprocess.run(f'{sys.executable} -m selfstab_ros.cli replay {log} --info | head -1',
                          shell=True, capture_output=True, text=True, timeout=120)  # noqa: S602
    assert done.stdout == f'Files:             {log}\n' and done.stderr == '', done.stderr


def _strings(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding='utf-8'))
    return [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
            and isinstance(n.value, str) and n.value.startswith('sim_bridge.')]


def test_only_the_composition_roots_tables_name_sim_bridge():
    """The package reaches sim_bridge by name in cli/__init__.py's two tables and nowhere else
    (an import is refused by test_import_direction; a string would go around it)."""
    named = {str(p.relative_to(ROOT)): _strings(p)
             for p in sorted((ROOT / 'selfstab_ros').rglob('*.py')) if _strings(p)}
    assert list(named) == ['selfstab_ros/cli/__init__.py'], named
    tables = {m for m, _ in SIM_BRIDGE_COMMANDS.values()} | set(PLUGINS)
    assert set(named['selfstab_ros/cli/__init__.py']) == tables
    assert all(m.startswith('selfstab_ros.cli.') for m, _ in PACKAGE_COMMANDS.values())
    assert set(COMMANDS) == set(PACKAGE_COMMANDS) | set(SIM_BRIDGE_COMMANDS)
