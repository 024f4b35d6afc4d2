"""The ``selfstab`` command line: one entry point for experiments, benchmarks, tools and the demo.

Each subcommand lives in its own module with a ``main(argv) -> int``; this file only dispatches,
so ``selfstab --help`` stays fast and a subcommand's dependencies load only when it runs.
"""
from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

#: subcommand -> (module, one-line help). Two-word commands are written "experiment maze".
COMMANDS: dict[str, tuple[str, str]] = {
    'demo': ('sim_bridge.demo', 'end-to-end demo: sim bridge, policy, supervisor, recorder'),
    'example holonomic': ('sim_bridge.holonomic_example',
                          'the onboarding example end to end: spec, drive, learn, check, deploy'),
    'experiment maze': ('selfstab_ros.cli.experiment_maze',
                        "reproduce the paper's maze experiment (Table 3, Fig. 1)"),
    'experiment lander': ('selfstab_ros.cli.experiment_lander',
                          "reproduce the paper's lunar lander experiment (Fig. 2)"),
    'experiment strategies': ('selfstab_ros.cli.experiment_strategies',
                              'greedy vs field recovery on random walled mazes, with slip'),
    'experiment pushes': ('selfstab_ros.cli.experiment_pushes',
                          'lander: gusts mid-recovery detected (eta re-aimed), false alarms'),
    'train maze': ('selfstab_ros.cli.train_maze', 'train the maze Q-table, Omega and Psi'),
    'train lander': ('selfstab_ros.cli.train_lander', 'train the lander policy'),
    'train lander-transitions': ('selfstab_ros.cli.train_lander_transitions',
                                 'record transitions into the shipped lander models'),
    'check': ('selfstab_ros.cli.check',
              'recoverability check (paper eq. 3) of a model over its state space'),
    'call': ('selfstab_ros.cli.call',
             "the supervisor's services: save-model, enable, learn, lifecycle get/set"),
    'learn': ('selfstab_ros.cli.learn',
              "learn Omega and Psi from logs through the supervisor's arbiter"),
    'model': ('selfstab_ros.cli.model', 'model spec files: model init | info | merge'),
    'check continuous': ('selfstab_ros.cli.check_continuous',
                         'recoverability check (eq. 3) of a continuous model, on samples'),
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
    'bench sim': ('sim_bridge.benchmarks', 'simulated steps per second of each world'),
    'bench fleet': ('selfstab_ros.cli.bench_fleet',
                    'N robots at 50 Hz: one fleet process vs one process per robot'),
    'bench fleet-calls': ('selfstab_ros.cli.bench_fleet_calls',
                          "a fleet process's Python per safe state, robot by robot, by part"),
    'bench planner': ('selfstab_ros.cli.bench_planner',
                      'plan decision time with 10^6 recorded transitions, beside lookahead'),
    'experiment lander-eval': ('selfstab_ros.cli.experiment_lander_eval',
                               'plan vs lookahead vs greedy vs RL-only on the shoved lander'),
    'experiment lander-oracle': ('selfstab_ros.cli.experiment_lander_oracle',
                                 'lander: which excursions any controller could bring back'),
    'experiment holonomic': ('selfstab_ros.cli.experiment_holonomic',
                             'plan vs lookahead on the shoved holonomic (Twist) robot'),
}


def _usage() -> str:
    width = max(len(k) for k in COMMANDS)
    lines = ['usage: selfstab COMMAND [ARGS...]', '', 'commands:']
    lines += [f'  {name.ljust(width)}  {text}' for name, (_, text) in COMMANDS.items()]
    lines += ['', "'selfstab COMMAND --help' shows a command's options.",
              "'selfstab bench' runs every benchmark."]
    return '\n'.join(lines)


#: Simulation packages that register environments (the PyBullet lander) with Gymnasium. The
#: command line is the composition root that loads them, so the library never imports them.
PLUGINS = ('sim_bridge.envs',)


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
            print(f'selfstab: {name!r} is not available in this build ({exc})', file=sys.stderr)
            return 2
        raise
    from selfstab_ros.ros.network import DomainError
    try:
        return int(module.main(argv) or 0)
    except (DomainError, MissingExtra) as exc:  # a benchmark's SELFSTAB_*_DOMAIN_ID, an extra
        print(f'selfstab {name}: {exc}', file=sys.stderr)
        return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``selfstab`` subcommands; return the process exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ('-h', '--help', 'help'):
        print(_usage())
        return 0
    if len(args) >= 2 and f'{args[0]} {args[1]}' in COMMANDS:
        return _run(f'{args[0]} {args[1]}', args[2:])
    if args[0] in COMMANDS:
        return _run(args[0], args[1:])
    if args[0] == 'bench':
        code = 0
        for name in [k for k in COMMANDS if k.startswith('bench ')]:
            print(f'== selfstab {name}', flush=True)
            code = max(code, _run(name, args[1:]))
        return code
    print(f'selfstab: unknown command {" ".join(args[:2])!r}\n\n{_usage()}', file=sys.stderr)
    return 2


