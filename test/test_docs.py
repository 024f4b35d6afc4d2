"""The documentation tells the truth: its commands run, its files exist, it narrates no history.

README.md and docs/*.md fence their commands in two ways:

* ```` ```console ```` blocks are run. Each ``$ command`` line of a page runs in order in one
  scratch directory that holds copies of ``config/`` and ``docs/figures/`` and small logs of the
  onboarding example's robot (``drive_1.mcap``, ``drive_2.mcap``, ``deploy.mcap``, written by
  :mod:`selfstab_ros.testing.drives`). The lines after a command up to the next ``$`` are its
  output, checked by shape: in order, not necessarily adjacent, every number a wildcard and a
  run of spaces one space; a line ``...`` stands for lines left out. A command must exit 0,
  or the code a trailing ``# exit N`` on its line gives (a refusal the page shows).
  ``selfstab ARGS`` runs as ``python -m selfstab_ros.cli ARGS``; ``ros2 run selfstab_ros EXE``
  (or ``python -m`` of a node's module) starts the node, waits for its shown output (or its
  first line), interrupts it and expects exit 0.
* ```` ```sh ```` blocks are shown, not run (long experiments and benchmarks, installs, the
  ``make`` targets). Their commands are checked without running: a ``selfstab`` command must
  exist and list every option the line gives in its ``--help``; a ``make`` target must exist;
  ``ros2 run`` must name an executable, an existing params file and declared parameters.
  Install steps (``source``, ``git``, ``pip``, ``colcon`` ...) are not checked. Commands
  written inline in the prose and tables (```` `selfstab ...` ````, ```` `python -m ...` ````)
  are checked the same way.

* ```` ```pycon ```` blocks are Python sessions, run as doctests (``...`` matches anything,
  whitespace is normalised) in the same scratch directory, one namespace per page.

Other fences (``yaml``, ``python``, ``text``) are illustrations. The blocks of one page run in
well under a minute all together on two cores.
"""
from __future__ import annotations

import contextlib
import doctest
import glob
import importlib.util
import io
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / 'README.md', *(ROOT / 'docs').glob('*.md')])
#: pages written from the source elsewhere (the CLI reference from argparse): links to them
#: are checked once they exist
GENERATED_PAGES = {'docs/cli.md'}
#: the pages whose prose this suite holds to the present tense (the others have their owners)
NARRATION_CHECKED = {'README.md', 'docs/architecture.md', 'docs/benchmarks.md', 'docs/core.md',
                     'docs/fleet.md', 'docs/install.md', 'docs/lander.md', 'docs/maze.md',
                     'docs/onboarding.md', 'docs/sim.md', 'docs/supervisor.md'}

NUMBER = re.compile(r'-?\d+(?:\.\d+)?(?:e[+-]?\d+)?')
NODE_START_S = 25.0
COMMAND_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class Block:
    """One fenced block of a page: its language, first line number and lines."""

    page: Path
    line: int
    lang: str
    lines: tuple[str, ...]

    @property
    def name(self) -> str:
        return f'{self.page.relative_to(ROOT)}:{self.line}'


def blocks(page: Path) -> list[Block]:
    """Return the fenced blocks of a Markdown page."""
    found, lang, start, body, indent = [], None, 0, [], ''
    for number, line in enumerate(page.read_text(encoding='utf-8').splitlines(), 1):
        fence = re.match(r'^(\s*)```(\S*)\s*$', line)
        if fence and lang is None:
            indent, lang, start, body = fence.group(1), fence.group(2), number, []
        elif fence:
            found.append(Block(page, start, lang, tuple(body)))
            lang = None
        elif lang is not None:  # a block inside a list item is indented with its fence
            body.append(line[len(indent):] if line.startswith(indent) else line)
    return found


def all_blocks(lang: str) -> list[Block]:
    return [b for page in PAGES for b in blocks(page) if b.lang == lang]


def joined(lines: list[str] | tuple[str, ...]) -> list[str]:
    """Join backslash-continued lines."""
    out, pending = [], ''
    for line in lines:
        if line.rstrip().endswith('\\'):
            pending += line.rstrip()[:-1] + ' '
        else:
            out.append(pending + line)
            pending = ''
    if pending:
        out.append(pending)
    return out


EXIT = re.compile(r'\s+# exit (\d+)$')


def exit_code(command: str) -> tuple[str, int]:
    """Return a console command without its ``# exit N`` and the code it must exit with."""
    match = EXIT.search(command)
    return (command[:match.start()], int(match.group(1))) if match else (command, 0)


def console_steps(block: Block) -> list[tuple[str, list[str]]]:
    """Return (command, expected output lines) of a console block."""
    steps: list[tuple[str, list[str]]] = []
    lines = list(block.lines)
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith('$ '):
            command = line[2:]
            while command.rstrip().endswith('\\') and i + 1 < len(lines):
                i += 1
                command = command.rstrip()[:-1] + ' ' + lines[i].strip()
            steps.append((command, []))
        elif line.strip():
            assert steps, f'{block.name}: output before the first $ command'
            steps[-1][1].append(line)
        i += 1
    return steps


def words(command: str) -> list[str]:
    return shlex.split(command, comments=True)


def entry_points() -> dict[str, str]:
    """Return the console scripts of setup.py: executable -> module."""
    text = (ROOT / 'setup.py').read_text(encoding='utf-8')
    return dict(re.findall(r"'(\w+) = ([\w.]+):main'", text))


ENTRY_POINTS = entry_points()
NODE_MODULES = {m for m in ENTRY_POINTS.values() if m != 'selfstab_ros.cli'}


def strip_prefix(argv: list[str]) -> list[str]:
    """Drop what only sets up the environment: VAR=value, nice -n N, with_local_ros.sh."""
    argv = list(argv)
    while argv:
        if re.match(r'^[A-Z_][A-Z0-9_]*=', argv[0]):
            argv = argv[1:]
        elif argv[0] == 'nice':
            argv = argv[3:] if len(argv) > 2 and argv[1] == '-n' else argv[1:]
        elif argv[0].endswith('with_local_ros.sh'):
            argv = argv[1:]
        else:
            return argv
    return argv


def to_python(argv: list[str]) -> tuple[list[str] | None, bool]:
    """Return (the argv to run with this interpreter, whether it is a node), or (None, False)."""
    argv = strip_prefix(argv)
    if not argv:
        return None, False
    if argv[0] == 'selfstab':
        return ['-m', 'selfstab_ros.cli', *argv[1:]], False
    if argv[:3] == ['ros2', 'run', 'selfstab_ros'] and len(argv) > 3:
        module = ENTRY_POINTS[argv[3]]
        return ['-m', module, *argv[4:]], module in NODE_MODULES
    if Path(argv[0]).name in ('python', 'python3', 'python3.11') and argv[1:2] == ['-m']:
        return ['-m', *argv[2:]], argv[2] in NODE_MODULES
    return None, False


# -- output shape ---------------------------------------------------------------------------

def shape(line: str) -> re.Pattern[str]:
    """The regular expression a shown output line stands for: numbers wildcarded."""
    text = ' '.join(line.split())
    parts, last = [], 0
    for match in NUMBER.finditer(text):
        parts.append(re.escape(text[last:match.start()]))
        parts.append(NUMBER.pattern)
        last = match.end()
    parts.append(re.escape(text[last:]))
    return re.compile(''.join(parts))


def unmatched(expected: list[str], output: str) -> list[str]:
    """Return the shown lines the output lacks (in order, numbers wildcarded), [] if none."""
    actual = [' '.join(x.split()) for x in output.splitlines()]
    want = [x for x in expected if x.strip() != '...']
    i = 0
    for n, line in enumerate(want):
        pattern = shape(line)
        while i < len(actual) and not pattern.fullmatch(actual[i]):
            i += 1
        if i == len(actual):
            return want[n:]
        i += 1
    return []


def test_shape_wildcards_numbers_and_keeps_words():
    out = 'wrote m.npz: 598 transitions, |Psi| 600 (600 safe)\n  recovered: 7 of 9 (77.8%)'
    assert unmatched(['wrote m.npz: 600 transitions, |Psi| 601 (601 safe)', '...',
                      'recovered: 300 of 300 (100.0%)'], out) == []
    assert unmatched(['wrote m.npz: 600 steps'], out) == ['wrote m.npz: 600 steps']
    assert unmatched(['recovered: 1 of 1 (100%)', 'wrote m.npz: 1 transitions, |Psi| 1 (1 safe)'],
                     out) == ['wrote m.npz: 1 transitions, |Psi| 1 (1 safe)']


# -- running console blocks ------------------------------------------------------------------

def scratch(directory: Path, block: Block) -> None:
    """Prepare a console block's working directory (once per directory)."""
    if not (directory / 'config').exists():
        shutil.copytree(ROOT / 'config', directory / 'config')
        shutil.copytree(ROOT / 'docs' / 'figures', directory / 'docs' / 'figures')
    if any('.mcap' in line for line in block.lines) and not (directory / 'deploy.mcap').exists():
        from selfstab_ros.testing.drives import write_drive_log
        write_drive_log(directory / 'drive_1.mcap', steps=300, seed=1)
        write_drive_log(directory / 'drive_2.mcap', steps=300, seed=2)
        write_drive_log(directory / 'deploy.mcap', steps=600, seed=5, shove_every=60,
                        executed=True)


def environment() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND='Agg', PYTHONUNBUFFERED='1')
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')]).rstrip(os.pathsep)
    return env


def expand(argv: list[str], cwd: Path) -> list[str]:
    out = []
    for arg in argv:
        matches = sorted(glob.glob(arg, root_dir=cwd)) if '*' in arg else []
        out += matches or [arg]
    return out


def run_command(argv: list[str], cwd: Path) -> tuple[int, str]:
    done = subprocess.run([sys.executable, *argv], cwd=cwd, env=environment(), text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          timeout=COMMAND_TIMEOUT_S)
    return done.returncode, done.stdout


def run_node(argv: list[str], cwd: Path, expected: list[str],
             wanted: int = 0) -> tuple[int, str]:
    """Start a node, wait for its shown output (or its first line), interrupt it.

    A node shown refusing its arguments (``wanted`` not 0) is left to exit by itself.
    """
    log = cwd / f'node_{time.monotonic_ns()}.log'
    with open(log, 'w', encoding='utf-8') as sink:
        process = subprocess.Popen([sys.executable, *argv], cwd=cwd, env=environment(),
                                   stdout=sink, stderr=subprocess.STDOUT, text=True)
        try:
            deadline = time.monotonic() + NODE_START_S
            while time.monotonic() < deadline and process.poll() is None:
                text = log.read_text(encoding='utf-8')
                if (not unmatched(expected, text)) if expected else text.strip():
                    break
                time.sleep(0.2)
            if process.poll() is None and not wanted:
                process.send_signal(signal.SIGINT)
            code = process.wait(timeout=20)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    return code, log.read_text(encoding='utf-8')


RUNNABLE = ('console', 'pycon')
RUN_PAGES = [p for p in PAGES if any(b.lang in RUNNABLE for b in blocks(p))]


def run_pycon(block: Block, namespace: dict) -> None:
    """Run a pycon block as a doctest (ELLIPSIS, NORMALIZE_WHITESPACE) in ``namespace``."""
    test = doctest.DocTestParser().get_doctest('\n'.join(block.lines), namespace, block.name,
                                               str(block.page), block.line)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = io.StringIO()
    runner.run(test, out=report.write, clear_globs=False)
    assert runner.failures == 0, f'{block.name}:\n{report.getvalue()}'


@pytest.mark.parametrize('page', RUN_PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_runnable_blocks_run(page, tmp_path, monkeypatch):
    """The console and pycon blocks of a page run in order in one scratch directory."""
    page_blocks = [b for b in blocks(page) if b.lang in RUNNABLE]
    for block in page_blocks:
        scratch(tmp_path, block)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in page_blocks:
        if block.lang == 'pycon':
            run_pycon(block, namespace)
            continue
        for shown, expected in console_steps(block):
            command, wanted = exit_code(shown)
            argv, node = to_python(expand(words(command), tmp_path))
            assert argv is not None, (f'{block.name}: a console block runs selfstab, python -m '
                                      f'and ros2 run selfstab_ros commands only: {command!r}')
            code, output = (run_node(argv, tmp_path, expected, wanted) if node
                            else run_command(argv, tmp_path))
            assert code == wanted, (f'{block.name}: {command!r} exited {code}, not {wanted}:\n'
                                    f'{output}')
            missing = unmatched(expected, output)
            assert not missing, (f'{block.name}: {command!r} did not print {missing[0]!r} '
                                 f'(numbers are wildcards); it printed:\n{output}')


# -- checking shown commands ------------------------------------------------------------------

def command_key(argv: list[str]) -> tuple[str, list[str]]:
    """Return the selfstab command an argv (after ``selfstab``) names, and the rest."""
    from selfstab_ros.cli import COMMANDS
    if len(argv) >= 2 and f'{argv[0]} {argv[1]}' in COMMANDS:
        return f'{argv[0]} {argv[1]}', argv[2:]
    groups = {name.split()[0] for name in COMMANDS if ' ' in name}
    if argv and (argv[0] in COMMANDS or argv[0] in groups or argv[0] == '--version'):
        return argv[0], argv[1:]
    raise AssertionError(f'no selfstab command {" ".join(argv[:2])!r}')


_HELP: dict[tuple[str, ...], str] = {}


def help_text(argv: list[str]) -> str:
    """Return what ``selfstab ARGV --help`` prints (in this process; cached)."""
    key = tuple(argv)
    if key not in _HELP:
        from selfstab_ros import cli
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            try:
                cli.main([*argv, '--help'])
            except SystemExit:
                pass
        _HELP[key] = out.getvalue()
    return _HELP[key]


def options(argv: list[str]) -> list[str]:
    """Return the option names (``--name``, ``-o``) of an argv, values and ROS args left out."""
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    return [a.split('=')[0] for a in argv if re.match(r'^--?[A-Za-z]', a)]


def check_selfstab(argv: list[str], where: str) -> None:
    if not argv or argv[0] in ('-h', '--help', 'help', '--version') or argv[0].startswith('CMD'):
        return  # CMD: the placeholder of a command in the convention's text
    key, rest = command_key(argv)
    if key == 'bench' or ' ' not in key and key not in __import__('selfstab_ros.cli').cli.COMMANDS:
        return  # a group (selfstab experiment): its subcommands are checked where named
    text = help_text(key.split())
    sub = [w for w in rest[:1] if not w.startswith('-')]
    if sub and key in ('model', 'call'):
        text += help_text([*key.split(), *sub])
    for option in options(rest):
        assert re.search(rf'(?<![\w-]){re.escape(option)}(?![\w-])', text), (
            f'{where}: selfstab {key} has no option {option}')


def declared(executable: str) -> set[str] | None:
    """Return the parameter names a node executable declares (None: not known here)."""
    from selfstab_ros.supervisor import params as supervisor
    names = {p.name for p in supervisor.PARAMETERS}
    if executable == 'supervisor':
        return names
    if executable == 'fleet':
        return names | {'robots', 'fleet_executor', 'fleet_diagnostics'}
    if executable == 'recorder':
        from selfstab_ros.ros.recorder import PARAMETERS
    elif executable == 'sim_bridge':
        from sim_bridge.bridge_params import PARAMETERS
    elif executable == 'policy':
        from sim_bridge.policies import PARAMETERS
    else:
        return None
    return {p.name for p in PARAMETERS}


def data_path(path: str) -> Path:
    """Return where a documented path lies in the checkout (the share maps to it)."""
    if 'share/selfstab_ros/' in path:
        path = path.split('share/selfstab_ros/', 1)[1]
    return ROOT / path


#: what a page writes where the reader puts a file of their own
PLACEHOLDERS = {'...', 'P', 'PARAMS.yaml', 'FILE'}


def check_ros_args(executable: str, argv: list[str], where: str) -> None:
    if '--ros-args' not in argv:
        return
    ros = argv[argv.index('--ros-args') + 1:]
    names = declared(executable)
    for flag, value in zip(ros, ros[1:]):
        if flag == '--params-file' and value not in PLACEHOLDERS:
            assert data_path(value).exists(), f'{where}: no params file {value}'
        if flag == '-p' and names is not None:
            name = value.split(':=')[0]
            assert name in names or name.startswith(('commands.', 'qos.')), (
                f'{where}: {executable} declares no parameter {name!r}')


def makefile_targets() -> set[str]:
    text = (ROOT / 'Makefile').read_text(encoding='utf-8')
    return set(re.findall(r'^([\w-]+):', text, flags=re.M))


def check_shown(command: str, where: str) -> None:
    """Check one shown (not run) command as the module docstring says."""
    argv = strip_prefix(words(command))
    if not argv:
        return
    if argv[0] == 'make':
        for target in [a for a in argv[1:] if '=' not in a and not a.startswith('-')]:
            assert target in makefile_targets(), f'{where}: no make target {target!r}'
        return
    if argv[0] == 'selfstab':
        check_selfstab(argv[1:], where)
        return
    if argv[:2] == ['ros2', 'run']:
        assert argv[2] == 'selfstab_ros' and argv[3] in ENTRY_POINTS, f'{where}: {command!r}'
        if argv[3] == 'selfstab':
            check_selfstab(argv[4:], where)
        check_ros_args(argv[3], argv[4:], where)
        return
    if argv[:2] == ['ros2', 'launch']:
        assert (ROOT / 'launch' / argv[3]).exists(), f'{where}: no launch file {argv[3]}'
        return
    if Path(argv[0]).name.startswith('python') and argv[1:2] == ['-m']:
        module = argv[2]
        if module == 'selfstab_ros.cli':
            check_selfstab(argv[3:], where)
        elif module == 'pytest':
            for path in [a for a in argv[3:] if a.startswith('test/')]:
                assert (ROOT / path.split('::')[0]).exists(), f'{where}: no test file {path}'
        else:
            assert importlib.util.find_spec(module) is not None, f'{where}: no module {module}'
            executable = next((e for e, m in ENTRY_POINTS.items() if m == module), '')
            check_ros_args(executable, argv[3:], where)


def shown_commands() -> list[tuple[str, str]]:
    out = []
    for block in [*all_blocks('sh'), *all_blocks('console')]:
        # a console command shown failing (``# exit N``) may name what does not exist on purpose
        lines = [x[2:] if block.lang == 'console' else x for x in block.lines
                 if block.lang != 'console' or x.startswith('$ ') and not EXIT.search(x)]
        out += [(f'{block.name}', command) for command in joined(lines) if command.strip()]
    return out


INLINE = re.compile(r'`((?:selfstab|python -m) [^`]+)`')


def inline_commands() -> list[tuple[str, str]]:
    """Return the commands written inline (`selfstab ...`, `python -m ...`) in the pages."""
    return [(f'{page.relative_to(ROOT)}:{n}', command) for page in PAGES
            for n, line in enumerate(page.read_text(encoding='utf-8').splitlines(), 1)
            for command in INLINE.findall(line.replace('\\|', '|')) if '<' not in command]


def test_every_shown_command_names_what_exists():
    problems = []
    for where, command in [*shown_commands(), *inline_commands()]:
        try:
            check_shown(command, where)
        except AssertionError as exc:
            message = str(exc).splitlines()[0]
            problems.append(message if message.startswith(where) else f'{where}: {message}')
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('command', [
    'selfstab experiment maze --no-such-option',
    'selfstab no-such-command',
    'make no-such-target',
    'ros2 run selfstab_ros supervisor --ros-args -p no_such_parameter:=1',
    'ros2 run selfstab_ros supervisor --ros-args --params-file config/no_such.yaml',
    'python -m selfstab_ros.no_such_module'])
def test_the_shown_command_check_fails_on_what_does_not_exist(command):
    with pytest.raises(AssertionError):
        check_shown(command, 'here')


def test_no_unfenced_or_untyped_command_blocks():
    """A block of commands says whether it runs (console) or is only shown (sh)."""
    for page in PAGES:
        for block in blocks(page):
            assert block.lang, f'{block.name}: a fence without a language'
            assert block.lang not in ('bash', 'shell'), (
                f'{block.name}: use console (run by the tests) or sh (shown)')


# -- files, links, history -------------------------------------------------------------------

LINK = re.compile(r'\]\(([^)#\s]+)(?:#[^)]*)?\)')


def test_links_and_figures_resolve():
    for page in PAGES:
        for target in LINK.findall(page.read_text(encoding='utf-8')):
            if re.match(r'^[a-z]+:', target):
                continue
            path = (page.parent / target).resolve()
            relative = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else ''
            if relative in GENERATED_PAGES and not path.exists():
                continue
            assert path.exists(), f'{page.relative_to(ROOT)}: broken link {target}'


def test_docs_figures_hold_only_what_the_docs_show():
    text = '\n'.join(page.read_text(encoding='utf-8') for page in PAGES)
    for figure in sorted((ROOT / 'docs' / 'figures').rglob('*')):
        if figure.is_file():
            name = figure.relative_to(ROOT / 'docs').as_posix()
            assert name in text, f'docs/{name} is shown by no page: remove it'


HISTORY = re.compile(r'\b(session|round|issue|sprint|iteration)s?[ _-]?#?\d+'
                     r'|\b(first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth)'
                     r'[ _-](round|session|pass)\b|#\d{2,}\b', re.I)
NARRATION = re.compile(r'\b(used to|fixed since|until session|this session|'
                       r'this round|earlier session|in the old way|the old way|as before)\b',
                       re.I)


def test_no_page_or_figure_names_a_round_of_work_or_an_issue():
    found = [f'{p.relative_to(ROOT)}:{n}: {line.strip()}' for p in PAGES
             for n, line in enumerate(p.read_text(encoding='utf-8').splitlines(), 1)
             if HISTORY.search(line)]
    found += [f'docs/figures/{f.name}' for f in (ROOT / 'docs' / 'figures').rglob('*')
              if HISTORY.search(f.name)]
    assert not found, 'development history belongs in CHANGELOG.rst and git:\n' + '\n'.join(found)


#: every text the package ships or tests with: code, comments, docstrings, help, configs
SOURCES = sorted(f for d in ('selfstab_ros', 'sim_bridge', 'test', 'config', '.ci')
                 for f in (ROOT / d).rglob('*')
                 if f.is_file() and f.suffix in {'.py', '.yaml', '.txt', '.sh', ''}
                 and f != Path(__file__).resolve() and '__pycache__' not in f.parts)


def test_no_source_names_a_round_of_work_or_an_issue():
    found = [f'{p.relative_to(ROOT)}:{n}: {line.strip()}' for p in SOURCES
             for n, line in enumerate(p.read_text(encoding='utf-8', errors='replace')
                                      .splitlines(), 1)
             if HISTORY.search(line)]
    assert not found, 'development history belongs in CHANGELOG.rst and git:\n' + '\n'.join(
        found)


def test_pages_describe_the_software_as_it_is():
    found = [f'{p.relative_to(ROOT)}:{n}: {line.strip()}' for p in PAGES
             if p.relative_to(ROOT).as_posix() in NARRATION_CHECKED
             for n, line in enumerate(p.read_text(encoding='utf-8').splitlines(), 1)
             if NARRATION.search(line)]
    assert not found, 'say what the software does, not what it did:\n' + '\n'.join(found)


def test_readme_is_a_product_page():
    lines = (ROOT / 'README.md').read_text(encoding='utf-8').splitlines()
    assert len(lines) <= 200, f'README.md has {len(lines)} lines; the details go to docs/'
    for block in blocks(ROOT / 'README.md'):
        assert len(block.lines) <= 15, f'{block.name}: {len(block.lines)} lines in one block'


def test_changelog_has_one_section_per_release():
    text = (ROOT / 'CHANGELOG.rst').read_text(encoding='utf-8')
    headings = re.findall(r'^(Forthcoming|\d+\.\d+\.\d+ \(\d{4}-\d{2}-\d{2}\))\n-+$', text,
                          flags=re.M)
    assert headings and headings[0] == 'Forthcoming', headings
    assert len(headings) == len(set(headings)) >= 3
