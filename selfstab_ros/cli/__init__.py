"""The ``selfstab`` command line: one entry point for experiments, benchmarks, tools and the demo.

Each command lives in its own module with a ``main(argv) -> int``; this file only dispatches,
so ``selfstab --help`` stays fast and a command's dependencies load only when it runs. The
convention every command follows (exit codes, one-line errors, options) is docs/cli.md.

This is the package's composition root, the one place that reaches beyond the library: the
commands of :data:`SIM_BRIDGE_COMMANDS` live in ``sim_bridge`` (PyBullet worlds, the demo), a
package beside ``selfstab_ros`` that imports it, and :data:`PLUGINS` register its Gymnasium
environments. Both are named here as strings and imported when a command runs, so nothing in
``selfstab_ros`` imports ``sim_bridge`` (test_import_direction) and a build without it still
runs every other command; ``test_dispatch`` checks that these tables are the only places
``selfstab_ros`` names ``sim_bridge``.
"""
from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from selfstab_ros.commandline import silence_closed_stdout

#: command -> (module, one-line help), for the commands of this package. Two-word commands are
#: written "experiment maze".
PACKAGE_COMMANDS: dict[str, tuple[str, str]] = {
    'experiment maze': ('selfstab_ros.cli.experiment_maze',
                        "reproduce the paper's maze experiment (Table 3, Fig. 1)"),
    'experiment lander': ('selfstab_ros.cli.experiment_lander',
                          "reproduce the paper's lunar lander experiment (Fig. 2)"),
    'experiment strategies': ('selfstab_ros.cli.experiment_strategies',
                              'greedy vs field recovery on random walled mazes, with slip'),
    'experiment pushes': ('selfstab_ros.cli.experiment_pushes',
                          'lander: gusts mid-recovery detected (eta re-aimed), false alarms'),
    'experiment lander-eval': ('selfstab_ros.cli.experiment_lander_eval',
                               'plan vs lookahead vs greedy vs RL-only on the shoved lander'),
    'experiment lander-oracle': ('selfstab_ros.cli.experiment_lander_oracle',
                                 'lander: which excursions any controller could bring back'),
    'experiment holonomic': ('selfstab_ros.cli.experiment_holonomic',
                             'plan vs lookahead on the shoved holonomic (Twist) robot'),
    'experiment diffdrive': ('selfstab_ros.cli.experiment_diffdrive',
                             'the shoved differential-drive base: strategies and the check'),
    'train maze': ('selfstab_ros.cli.train_maze', 'train the maze Q-table, Omega and Psi'),
    'train lander': ('selfstab_ros.cli.train_lander', 'train the lander policy'),
    'train lander-transitions': ('selfstab_ros.cli.train_lander_transitions',
                                 'record transitions into the shipped lander models'),
    'check': ('selfstab_ros.cli.check',
              'recoverability check (paper eq. 3) of a model over its state space'),
    'check continuous': ('selfstab_ros.cli.check_continuous',
                         'recoverability check (eq. 3) of a continuous model, on samples'),
    'call': ('selfstab_ros.cli.call',
             "the supervisor's services: save-model, enable, learn, lifecycle get/set"),
    'learn': ('selfstab_ros.cli.learn',
              "learn Omega and Psi from logs through the supervisor's arbiter"),
    'model': ('selfstab_ros.cli.model', 'model spec files: model init | info | merge'),
    'replay': ('selfstab_ros.cli.replay', 'replay an MCAP log, or a what-if analysis'),
    'reindex': ('selfstab_ros.cli.reindex',
                'rebuild summary, indexes and metadata.yaml of a killed recording'),
    'fuzz': ('selfstab_ros.cli.fuzz', 'corrupt-input campaign: mutated MCAP copies, replayed'),
    'whatif': ('selfstab_ros.cli.whatif',
               'what-if over many logs (Dask fan-out with --workers), with totals'),
    'bench core': ('selfstab_ros.cli.bench_core',
                   'stabilizer decision time vs |Psi|: KD-tree against linear scan'),
    'bench supervisor': ('selfstab_ros.cli.bench_supervisor',
                         'supervisor latency against a bare rclpy relay'),
    'bench recorder': ('selfstab_ros.cli.bench_recorder', 'recorder throughput and drops'),
    'bench learn': ('selfstab_ros.cli.bench_learn',
                    'learning from 24 logs: serial against 1 and 2 Dask workers'),
    'bench fleet': ('selfstab_ros.cli.bench_fleet',
                    'N robots at 50 Hz: one fleet process vs one process per robot'),
    'bench fleet-calls': ('selfstab_ros.cli.bench_fleet_calls',
                          "a fleet process's Python per safe state, robot by robot, by part"),
    'bench planner': ('selfstab_ros.cli.bench_planner',
                      'decision times: plan (10^6 transitions), lookahead, shield'),
}
#: command -> (module, one-line help), for the commands the sim_bridge package provides.
SIM_BRIDGE_COMMANDS: dict[str, tuple[str, str]] = {
    'demo': ('sim_bridge.demo', 'end-to-end demo: sim bridge, policy, supervisor, recorder'),
    'example holonomic': ('sim_bridge.holonomic_example',
                          'the onboarding example end to end: spec, drive, learn, check, deploy'),
    'example diffdrive': ('sim_bridge.diffdrive_example',
                          'the differential-drive example: spec, drive, learn, check, deploy'),
    'bench sim': ('sim_bridge.benchmarks', 'simulated steps per second of each world'),
}
#: Every command, as ``selfstab --help`` lists them.
COMMANDS: dict[str, tuple[str, str]] = {
    **{k: v for k, v in SIM_BRIDGE_COMMANDS.items() if k != 'bench sim'},
    **PACKAGE_COMMANDS, 'bench sim': SIM_BRIDGE_COMMANDS['bench sim'],
}
#: Simulation packages that register environments (the PyBullet lander) with Gymnasium, loaded
#: before an experiment or a training runs.
PLUGINS = ('sim_bridge.envs',)
#: What the subcommands of each group are called in an error.
GROUPS = {'experiment': 'experiment', 'bench': 'benchmark', 'train': 'training',
          'example': 'example'}
#: ``selfstab bench all ARGS``: every benchmark in turn, the dispatcher's own loop.
BENCH_ALL = 'bench all'


def _version() -> str:
    from selfstab_ros import __version__
    return __version__


def _usage() -> str:
    width = max(len(k) for k in [*COMMANDS, BENCH_ALL])
    lines = ['usage: selfstab [--version] COMMAND [ARGS...]', '', 'commands:']
    last_bench = [k for k in COMMANDS if k.startswith('bench ')][-1]
    for name, (_, text) in COMMANDS.items():
        lines.append(f'  {name.ljust(width)}  {text}')
        if name == last_bench:
            lines.append(f'  {BENCH_ALL.ljust(width)}  every benchmark in turn, each with ARGS')
    lines += ['', "'selfstab COMMAND --help' shows a command's options; docs/cli.md the exit "
              'codes (0 done, 1 a check failed, 2 a usage or input error).']
    return '\n'.join(lines)


def _subcommands(group: str) -> list[str]:
    names = [k.split(' ', 1)[1] for k in COMMANDS if k.startswith(group + ' ')]
    return [*names, 'all'] if group == 'bench' else names


def _group_help(group: str) -> str:
    width = max(len(k) for k in COMMANDS)
    lines = [f'usage: selfstab {group} {GROUPS[group].upper()} [ARGS...]', '',
             f'{GROUPS[group]}s:']
    for name, (_, text) in COMMANDS.items():
        if name.startswith(group + ' '):
            lines.append(f'  {name.split(" ", 1)[1].ljust(width)}  {text}')
    if group == 'bench':
        lines.append(f'  {"all".ljust(width)}  every benchmark in turn, each with ARGS')
    lines += ['', f"'selfstab {group} {GROUPS[group].upper()} --help' shows its options."]
    return '\n'.join(lines)


def _error(prog: str, message: str) -> int:
    print(f'{prog}: error: {message}', file=sys.stderr)
    return 2


def _load_plugins() -> None:
    from selfstab_ros.extras import MissingExtra
    for name in PLUGINS:
        try:
            importlib.import_module(name)
        except MissingExtra:
            continue  # its extra is not installed, so there is no Gymnasium to register with
        except ModuleNotFoundError as exc:
            if not (exc.name and name.startswith(exc.name)):
                raise  # the plugin is there but something it needs is not: say so


def _run(name: str, argv: list[str]) -> int:
    module_name, _ = COMMANDS[name]
    if name.startswith(('experiment ', 'train ')):
        _load_plugins()
    from selfstab_ros.extras import MissingExtra
    try:
        module = importlib.import_module(module_name)
    except MissingExtra as exc:  # the command's extra is not installed: one line naming it
        print(f'selfstab {name}: {exc}', file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return _error(f'selfstab {name}', f'not available in this build ({exc})')
        raise
    from selfstab_ros.ros.network import DomainError
    try:
        return int(module.main(argv) or 0)
    except (DomainError, MissingExtra) as exc:  # a benchmark's SELFSTAB_*_DOMAIN_ID, an extra
        return _error(f'selfstab {name}', str(exc))


def _bench_all(argv: list[str]) -> int:
    if any(a in ('-h', '--help') for a in argv):
        print(f'usage: selfstab {BENCH_ALL} [ARGS...]\n\nRuns every benchmark in turn '
              '(bench core, supervisor, ...), each with ARGS; exits with the highest code.')
        return 0
    code = 0
    for name in [k for k in COMMANDS if k.startswith('bench ')]:
        print(f'== selfstab {name}', flush=True)
        try:
            code = max(code, _run(name, argv))
        except SystemExit as exc:  # a benchmark that refuses ARGS: the next one still runs
            code = max(code, int(exc.code or 0) if isinstance(exc.code, int) else 2)
    return code


def _dispatch(args: list[str]) -> int:
    if not args or args[0] in ('-h', '--help', 'help'):
        print(_usage())
        return 0
    if args[0] == '--version':
        print(f'selfstab {_version()}')
        return 0
    if len(args) >= 2 and f'{args[0]} {args[1]}' in COMMANDS:
        return _run(f'{args[0]} {args[1]}', args[2:])
    if args[:2] == BENCH_ALL.split():
        return _bench_all(args[2:])
    if args[0] in COMMANDS:
        return _run(args[0], args[1:])
    group = args[0]
    if group in GROUPS:
        if len(args) >= 2 and args[1] in ('-h', '--help'):
            print(_group_help(group))
            return 0
        choices = ', '.join(_subcommands(group))
        if len(args) == 1:
            return _error(f'selfstab {group}', f'which {GROUPS[group]}? choose from {choices} '
                          f"('selfstab {group} --help' describes them)")
        return _error(f'selfstab {group}', f'unknown {GROUPS[group]} {args[1]!r}; choose '
                      f'from {choices}')
    return _error('selfstab', f"unknown command {args[0]!r}; 'selfstab --help' lists them")


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``selfstab`` commands; return the process exit code.

    A closed stdout (``selfstab replay --info FILE | head -1``) ends the command quietly,
    exit 0, as when it runs to the end.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        code = _dispatch(args)
        sys.stdout.flush()
    except BrokenPipeError:
        silence_closed_stdout()
        return 0
    return code
