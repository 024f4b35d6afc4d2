"""Every ``selfstab`` command follows the convention of docs/cli.md, checked command by command.

For each command of ``selfstab_ros.cli.COMMANDS``: ``--help`` exits 0 in plain text with every
option described and its default shown; an unknown option exits 2 with one line
``selfstab CMD: error: ...``; a missing input file exits 2 with one such line naming it; list
options are space-separated (no comma strings); ``--json`` is a flag; a model file is given as
``--model`` (or a positional argument). A corrupt model and a bad value exit 2 with one line.
Every command that reads a log has ``--allow-damaged`` and refuses a damaged log with one
error line and exit 1.

Each command runs in this process through ``selfstab_ros.cli.main``, as ``selfstab`` runs it.
The parsers are read back from the commands themselves: ``argparse``'s ``parse_known_args`` is
wrapped to keep the parser a command builds, so a command needs no hook for this test.

``NOT_YET`` lists the (command, rule) pairs of the commands being rebuilt elsewhere that do not
conform yet; each is a strict expected failure, so it fails as soon as its command conforms and
its entry is to be deleted.
"""
from __future__ import annotations

import argparse
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from selfstab_ros.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[3]
HOLONOMIC_PARAMS = str(ROOT / 'config' / 'supervisor_holonomic.yaml')
GRID_PARAMS = str(ROOT / 'config' / 'supervisor_grid.yaml')

#: (command, rule) -> what is not so yet. Integration deletes an entry when the command conforms.
NOT_YET: dict[tuple[str, str], str] = {}

#: Arguments that satisfy each command's required arguments, with inputs that do not exist
#: ({missing}), so that a bad option is the only usage error and a missing file the only
#: input error. Commands that read no input file have [] here and are in NO_INPUT.
ARGS: dict[str, list[str]] = {
    'check': ['{missing}'],
    'check continuous': ['{missing}'],
    'call': ['save-model'],
    'learn': ['{missing}', '--params-file', HOLONOMIC_PARAMS, '-o', '{tmp}/out.npz'],
    'model': ['info', '{missing}'],
    'replay': ['{missing}', '--info'],
    'reindex': ['{missing}'],
    'whatif': ['{missing}', '--model', '{missing}'],
    'train lander': ['--config', '{missing}', '--out', '{tmp}/out'],
    'train maze': ['--config', '{missing}', '--out', '{tmp}/out'],
    'train lander-transitions': ['--models-dir', '{missing}', '--envs', 'gym'],
    'experiment lander': ['--policy-file', '{missing}', '--out', '{tmp}/out'],
    'experiment maze': ['--models', '{missing}', '--out', '{tmp}/out'],
    'bench fleet': ['--from-csv', '{missing}'],
    'bench learn': ['--spec', '{missing}'],
}
#: Commands whose inputs are the package's own files or generated: no missing-file case.
NO_INPUT = {'demo', 'example holonomic', 'example diffdrive', 'experiment strategies',
            'experiment pushes', 'experiment lander-eval', 'experiment lander-oracle',
            'experiment holonomic', 'experiment diffdrive',
            'call', 'fuzz', 'bench core', 'bench supervisor', 'bench recorder',
            'bench fleet-calls', 'bench planner', 'bench sim'}
#: Commands that read a recorded log, and their arguments around it ({log}).
LOG_READERS: dict[str, list[str]] = {
    'replay': ['{log}', '--info'],
    'reindex': ['{log}', '--no-backup'],
    'whatif': ['{log}', '--model', '{model}', '--state-topic', 'odom', '--nominal-topic',
               'cmd_vel_policy', '--params-file', HOLONOMIC_PARAMS],
    'learn': ['{log}', '--params-file', HOLONOMIC_PARAMS, '--model', '{model}', '-o',
              '{tmp}/learned.npz', '--state-topic', 'odom', '--nominal-topic', 'cmd_vel_policy',
              '--no-progress'],
}
#: Commands that load a model, with a corrupt one ({bad}) and a readable log ({log}).
CORRUPT_MODEL: dict[str, list[str]] = {
    'check': ['{bad}'],
    'check continuous': ['{bad}'],
    'model': ['info', '{bad}'],
    'whatif': ['{log}', '--model', '{bad}'],
    'replay': ['{log}', '--what-if', '--model', '{bad}'],
    'learn': ['{log}', '--params-file', GRID_PARAMS, '--model', '{bad}', '-o', '{tmp}/o.npz'],
}
#: A value each of these commands refuses before any work, and what the line says.
BAD_VALUE: dict[str, tuple[list[str], str]] = {
    'replay': (['{log}', '--rate', '-1'], 'rate'),
    'experiment holonomic': (['--shove-probability', '1.5', '--out', '{tmp}/out'],
                             'shove_probability'),
    'experiment strategies': (['--slip', '2', '--out', '{tmp}/out'], 'slip'),
    'experiment diffdrive': (['--drive-shove-every', '-1', '--out', '{tmp}/out'],
                             'drive_shove_every'),
    'bench core': (['--queries', '0'], '--queries'),
    'call': (['enable', 'maybe'], 'maybe'),
    'demo': (['--domain-id', '150'], 'ephemeral port range'),
}
_MARKUP = re.compile(r'``|:(mod|func|class|meth|data|attr|obj|exc):`')
_COMMA_LIST = re.compile(r'\bcomma\b|comma-separated', re.IGNORECASE)


def cases(rule: str, names: Any = COMMANDS) -> list[Any]:
    """The commands to check for ``rule``, the NOT_YET ones as strict expected failures."""
    out = []
    for name in sorted(names):
        reason = NOT_YET.get((name, rule))
        marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
        out.append(pytest.param(name, id=name.replace(' ', '-'), marks=marks))
    return out


def run(words: list[str], capsys: Any) -> tuple[int, str, str]:
    """Run ``selfstab WORDS`` in this process; return (exit code, stdout, stderr)."""
    try:
        code = main(words)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return code, out, err


def argv(name: str, tmp_path: Path, table: dict[str, list[str]] = ARGS, **more: str) -> list[str]:
    """The command's words and its arguments, placeholders filled."""
    values = {'missing': str(tmp_path / 'missing' / 'input.file'), 'tmp': str(tmp_path), **more}
    return [*name.split(), *[a.format(**values) for a in table.get(name, [])]]


class _Captured(Exception):
    """Raised by the wrapped parse_known_args to stop the command once its parser is built."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser


def parser_of(name: str, monkeypatch: Any) -> argparse.ArgumentParser:
    """The parser ``selfstab NAME`` builds (the first one it parses with)."""
    def capture(self: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> Any:
        raise _Captured(self)

    monkeypatch.setattr(argparse.ArgumentParser, 'parse_known_args', capture)
    try:
        main([*name.split(), '--help'])
    except _Captured as got:
        return got.parser
    finally:
        monkeypatch.undo()
    raise AssertionError(f'selfstab {name} parses no arguments with argparse')


def parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """The parser and every subcommand's, depth first."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                yield from parsers(sub)


def options(parser: argparse.ArgumentParser) -> Iterator[tuple[argparse.ArgumentParser,
                                                                argparse.Action]]:
    """Every argument of the parser and its subcommands, with the parser it belongs to."""
    for p in parsers(parser):
        for action in p._actions:
            if not isinstance(action, (argparse._HelpAction, argparse._SubParsersAction,
                                       argparse._VersionAction)):
                yield p, action


def rendered_help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """An argument's help as ``--help`` shows it (the default appended where it is)."""
    return parser._get_formatter()._expand_help(action) if action.help else ''


def test_every_command_is_classified():
    assert set(ARGS) - NO_INPUT <= set(COMMANDS) and NO_INPUT <= set(COMMANDS)
    unclassified = set(COMMANDS) - NO_INPUT - {k for k, v in ARGS.items() if '{missing}' in
                                               ' '.join(v)}
    assert not unclassified, f'add these commands to ARGS or NO_INPUT: {unclassified}'
    assert {k for k, _ in NOT_YET} <= set(COMMANDS)


@pytest.mark.parametrize('name', cases('help'))
def test_help_exits_0_in_plain_text_with_every_option_and_its_default(name, capsys,
                                                                      monkeypatch):
    code, out, err = run([*name.split(), '--help'], capsys)
    assert code == 0 and out.startswith(f'usage: selfstab {name}') and err == ''
    assert not _MARKUP.search(out), _MARKUP.search(out)
    problems = []
    top = parser_of(name, monkeypatch)
    for p, action in options(top):
        label = f'{p.prog} {"/".join(action.option_strings) or action.dest}'
        text = rendered_help(p, action)
        if not text or action.help == argparse.SUPPRESS:
            problems.append(f'{label}: no help')
        elif (action.option_strings and action.nargs != 0 and not action.required
              and 'default' not in text):
            problems.append(f'{label}: no default shown')
    for p in parsers(top):  # the subcommands' help too
        assert not _MARKUP.search(p.format_help()), p.prog
    assert not problems, problems


@pytest.mark.parametrize('name', cases('unknown-option'))
def test_an_unknown_option_exits_2_with_one_line(name, tmp_path, capsys):
    code, out, err = run([*argv(name, tmp_path), '--no-such-option'], capsys)
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1, (code, err)
    assert lines[0].startswith(f'selfstab {name}') and ': error: ' in lines[0], lines
    assert '--no-such-option' in lines[0], lines


@pytest.mark.parametrize('name', cases('missing-input', [n for n in ARGS if n not in NO_INPUT]))
def test_a_missing_input_file_exits_2_with_one_line_naming_it(name, tmp_path, capsys):
    code, out, err = run(argv(name, tmp_path), capsys)
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1, (code, out, err)
    assert lines[0].startswith(f'selfstab {name}') and ': error: ' in lines[0], lines
    assert 'missing' in lines[0], lines  # the path of the missing file (or folder)
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('name', cases('lists'))
def test_list_options_are_space_separated_and_json_is_a_flag(name, monkeypatch):
    for p, action in options(parser_of(name, monkeypatch)):
        label = f'{p.prog} {"/".join(action.option_strings) or action.dest}'
        assert not _COMMA_LIST.search(action.help or ''), f'{label}: a comma list'
        assert not (isinstance(action.default, str) and ',' in action.default), (
            f'{label}: a comma-separated default {action.default!r}')
        if '--json' in action.option_strings:
            assert action.nargs == 0, f'{label}: --json takes no value, it prints JSON'


@pytest.mark.parametrize('name', cases('model-option'))
def test_a_model_file_is_given_as_model(name, monkeypatch):
    for p, action in options(parser_of(name, monkeypatch)):
        if action.metavar == 'MODEL' and action.option_strings:
            assert action.option_strings == ['--model'], f'{p.prog} {action.option_strings}'


@pytest.fixture
def inputs(tmp_path: Path) -> dict[str, str]:
    """A readable grid log and a file that is not a model."""
    from selfstab_ros.testing.synthetic import write_grid_run
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a model')
    return {'log': str(write_grid_run(tmp_path / 'grid.mcap', seconds=2)), 'bad': str(bad)}


@pytest.mark.parametrize('name', cases('corrupt-model', CORRUPT_MODEL))
def test_a_corrupt_model_exits_2_with_one_line_naming_it(name, inputs, tmp_path, capsys):
    code, out, err = run(argv(name, tmp_path, CORRUPT_MODEL, **inputs), capsys)
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1, (code, err)
    assert lines[0].startswith(f'selfstab {name}') and ': error: ' in lines[0], lines
    assert inputs['bad'] in lines[0], lines


@pytest.mark.parametrize('name', cases('bad-value', BAD_VALUE))
def test_a_bad_value_exits_2_with_one_line_naming_it(name, inputs, tmp_path, capsys):
    args, says = BAD_VALUE[name]
    table = {name: args}
    code, out, err = run(argv(name, tmp_path, table, **inputs), capsys)
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1, (code, err)
    assert lines[0].startswith(f'selfstab {name}') and ': error: ' in lines[0], lines
    assert says in lines[0], lines
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('name', cases('allow-damaged', LOG_READERS))
def test_every_command_that_reads_a_log_has_allow_damaged(name, monkeypatch):
    flags = {s for _, a in options(parser_of(name, monkeypatch)) for s in a.option_strings}
    assert '--allow-damaged' in flags


@pytest.fixture
def damaged(tmp_path: Path) -> dict[str, str]:
    """A drive log with one chunk's opcode zeroed (damaged, not cut off), and a model."""
    from mcap.opcode import Opcode

    from selfstab_ros.recording.fuzz import record_starts
    from selfstab_ros.testing.drives import write_drive_log
    log = write_drive_log(tmp_path / 'drive.mcap', steps=200, seed=1)
    data = bytearray(log.read_bytes())
    chunk = next(s for s in record_starts(bytes(data)) if data[s] == Opcode.CHUNK)
    data[chunk] = 0
    log.write_bytes(bytes(data))
    model = tmp_path / 'model.npz'
    assert main(['model', 'init', str(ROOT / 'config' / 'holonomic_spec.yaml'), '-o',
                 str(model)]) == 0
    return {'log': str(log), 'model': str(model)}


@pytest.mark.parametrize('name', cases('damaged-log', LOG_READERS))
def test_a_damaged_log_is_refused_with_one_error_line_and_exit_1(name, damaged, tmp_path,
                                                                capsys):
    capsys.readouterr()
    code, out, err = run(argv(name, tmp_path, LOG_READERS, **damaged), capsys)
    lines = err.splitlines()
    assert code == 1, (code, err)
    assert len(lines) == 1 and lines[0].startswith(f'selfstab {name}: error: '), lines
    assert f'{damaged["log"]} is DAMAGED' in lines[0] and '--allow-damaged' in lines[0], lines
    assert not (tmp_path / 'learned.npz').exists()


def test_allow_damaged_uses_what_is_readable(damaged, tmp_path, capsys):
    for name in ('replay', 'reindex'):
        code, _, err = run([*argv(name, tmp_path, LOG_READERS, **damaged), '--allow-damaged'],
                           capsys)
        assert code == 0, (name, err)
