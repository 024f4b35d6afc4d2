"""The end-to-end demo: ``selfstab demo [--quick]`` (``make demo``, ``make demo ARGS=--quick``).

Starts the graph of a robot stack on loopback, as separate processes (what ``ros2 run`` would
start): sim bridge (PyBullet, lock-step) -> ``state`` -> policy -> ``nominal_cmd`` ->
supervisor (``trigger: paired``) -> ``cmd`` -> sim bridge, plus the MCAP recorder on the
supervised maze run. Each world runs twice at once, in two namespaces and with the same seed:
``ss`` with the supervisor on (RL + SS) and ``rl`` with it disabled (``enabled: false``, pure
passthrough: RL only). The summary is computed from the topics alone (``episodes``,
``perturbations``, ``supervisor_events``): perturbations, recoveries, recovery time against the
extent, episode scores, side by side. DDS stays on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), in the domain of ``--domain-id``, else the
user's ``ROS_DOMAIN_ID``, else one from the process id, so ``ros2 topic echo /maze_ss/cmd`` in
another terminal of the same domain sees the run.

The graph's settings and processes are :mod:`sim_bridge.graph`, the watching node
:mod:`sim_bridge.watch`, the printed tables :mod:`sim_bridge.demo_summary`.
"""
from __future__ import annotations

import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from selfstab_ros.commandline import Parser, positive
from selfstab_ros.ros.network import GRAPH_DOMAIN_ENV, confine
from sim_bridge.args import domain_arg
from sim_bridge.demo_summary import recording_summary, summarize
from sim_bridge.graph import (
    LANDER_BRIDGE,
    LANDER_STRATEGY,
    MAZE_BRIDGE,
    POLICY,
    Run,
    lander_lambda,
    lander_model,
    node_parameters,
    start_bridge,
    start_graph,
    stop_process,
    supervisor_settings,
)
from sim_bridge.twin import GraphSetting
from sim_bridge.watch import Watch, run_world

PROG = 'selfstab demo'


@dataclass(frozen=True)
class DemoOptions:
    """One demo: episodes per run of each world (0 lander episodes: no lander), the maze."""

    episodes: int
    lander_episodes: int
    layout: str
    perturb_prob: float
    seed: int
    out: Path
    record: bool
    timeout: float


def lander_comparison(episodes: int, seed: int, model: Path) -> str:
    """Return RL-only vs greedy, plan, plan-mi and shield on the twin of the deployed lander graph.

    :mod:`sim_bridge.twin`: the bridge, policy and supervisor of the run above in one process,
    from the same parameters (the bridge's perturbations, the supervisor's YAML and overrides,
    ``model`` the file the node loads); the strategies' overrides are
    ``sim_bridge.parity.STRATEGIES``. Episode j is a run of its own with bridge seed
    ``seed + 30000 + j``, the same for every strategy (paired with RL-only).
    """
    from selfstab_ros.experiments import lander_eval as le
    from sim_bridge import twin_eval

    started = time.monotonic()
    seeds = [seed + 30_000 + i for i in range(episodes)]
    cells = twin_eval.compare_strategies(model, seeds, label=model.stem)
    return (f'== lander, in process: the twin of the deployed graph, strategies side by side '
            f'({episodes} episodes each, same seeds; the node runs {LANDER_STRATEGY}; '
            f'{time.monotonic() - started:.0f} s)\n' + le.markdown(cells))


def twin_check(runs: Sequence[Run], settings: dict[str, GraphSetting]) -> str:
    """Replay each run above in the twin and say whether its reports are the same.

    The episode, perturbation and recovery reports the demo received over DDS against the
    twin's (:func:`sim_bridge.parity.compare`), so the in-process table below speaks for the
    node only when this says identical.
    """
    from sim_bridge import parity, twin

    lines = []
    for run in runs:
        mine = twin.run(settings[run.namespace])
        dds = twin.TwinRun(run.results, run.perturbations, run.events)
        diffs = parity.compare(dds, mine)
        lines.append(f'  {run.label}: ' + ('identical to the twin' if not diffs
                                          else 'DIFFERENT from the twin: ' + '; '.join(diffs[:3])))
    return 'the runs above replayed in process (sim_bridge.twin):\n' + '\n'.join(lines)


def maze_text(o: DemoOptions) -> str:
    """The maze runs' settings, as the header and the summary name them."""
    return (f'layout {o.layout}, p = {o.perturb_prob} per step, pushes of '
            f'1-{MAZE_BRIDGE["perturb_max"]} cells (physical impulses), '
            f'{supervisor_settings("maze")["strategy"]} nudges, {o.episodes} episodes per run, '
            f'seed {o.seed}, {POLICY["maze"]} policy')


def lander_text(o: DemoOptions, model: Path) -> str:
    """The lander runs' settings, as the header and the summary name them."""
    return (f'lambda = {lander_lambda()}, nu = {supervisor_settings("lander")["nudge_period"]}, '
            f'{LANDER_STRATEGY} nudges, model {model.name}; a '
            f'{LANDER_BRIDGE["demand_impulse"]:g} N s shove at step '
            f'{LANDER_BRIDGE["perturb_at_step"]} of every episode, random shoves and gusts '
            f'(p = {LANDER_BRIDGE["perturb_prob"]} per step); {o.lander_episodes} episodes per '
            f'run, {POLICY["lander"]} policy')


def graph_settings(runs: Sequence[Run], o: DemoOptions, model: Path) -> dict[str, GraphSetting]:
    """Every run's node parameters, by namespace (the maze's perturbation probability set)."""
    settings = {}
    for run in runs:
        setting = node_parameters(run, seed=o.seed, layout=o.layout, model=model)
        if run.world == 'maze':
            setting = setting.with_bridge(perturb_prob=o.perturb_prob)
        settings[run.namespace] = setting
    return settings


def run_graphs(runs: Sequence[Run], settings: dict[str, GraphSetting], o: DemoOptions,
               record: Path | None) -> tuple[bool, list[int]]:
    """Start every run's graph, wait for their episodes, stop them; return (finished, codes).

    The bridges start once every supervisor is active (or 90 s have passed), so no early
    state meets an unconfigured supervisor, and once the recorder subscribes to the state and
    both commands, so it misses none of them; ``record`` goes to the first run.
    """
    watch = Watch(runs)
    try:
        for run in runs:
            start_graph(run, settings[run.namespace], logs=o.out,
                        record=record if run is runs[0] else None)
        print(f'started policy and supervisor{" and recorder" if record else ""} of '
              f'{len(runs)} runs; waiting for the supervisors to be active', flush=True)
        late = watch.wait_active(runs, 90.0)
        if late:
            print(f'  supervisors not active after 90 s: {[r.namespace for r in late]}; '
                  'starting anyway', flush=True)
        late = watch.wait_recording(runs, ('state', 'nominal_cmd', 'cmd'), 60.0)
        if late:
            print(f'  recorder of {late[0].namespace} not subscribed after 60 s; starting '
                  'anyway', flush=True)
        for run in runs:
            start_bridge(run, settings[run.namespace], logs=o.out)
        print(f'started the {len(runs)} sim bridges; episodes:', flush=True)
        finished = run_world(list(runs), watch, o.timeout)
        return finished, [stop_process(p) for r in runs for p in r.procs]
    finally:
        for run in runs:
            for proc in run.procs:
                stop_process(proc)
        watch.close()


def parser() -> Parser:
    """The options of ``selfstab demo``."""
    p = Parser(PROG, __doc__, paragraphs=1)
    p.add_argument('--quick', action='store_true', help='a short run (about 30 s)')
    p.add_argument('--episodes', type=positive,
                   help='maze episodes per run (default: 1000; 50 with --quick)')
    p.add_argument('--lander-episodes', type=int,
                   help='lander episodes per run, 0 skips the lander (default: 20; 2 with '
                   '--quick)')
    p.add_argument('--layout', default='open', choices=('open', 'walls'), help='maze layout')
    p.add_argument('--perturb-prob', type=float, default=0.05,
                   help='maze perturbation probability per step (the paper: 0.05)')
    p.add_argument('--seed', type=int, default=0, help='seed of every node')
    p.add_argument('--domain-id', type=domain_arg,
                   help='ROS domain, 0..101 (default: ROS_DOMAIN_ID, else one from the pid)')
    p.add_argument('--out', type=Path,
                   help='directory for logs and the MCAP recording (default: a new temporary '
                   'one)')
    p.add_argument('--no-record', action='store_true', help='do not start the recorder')
    p.add_argument('--timeout', type=float, default=900.0, help='seconds at most')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit code (0 when every run finished, else 1)."""
    args = parser().parse_args(argv)
    domain = confine(args.domain_id, env=GRAPH_DOMAIN_ENV)
    o = DemoOptions(
        episodes=args.episodes or (50 if args.quick else 1000),
        lander_episodes=(args.lander_episodes if args.lander_episodes is not None
                         else (2 if args.quick else 20)),
        layout=args.layout, perturb_prob=args.perturb_prob, seed=args.seed,
        out=args.out or Path(tempfile.mkdtemp(prefix='selfstab_demo_')),
        record=not args.no_record, timeout=args.timeout)
    o.out.mkdir(parents=True, exist_ok=True)
    begin = time.monotonic()
    print(f'{PROG}: loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), '
          f'ROS_DOMAIN_ID={domain}; logs in {o.out}', flush=True)
    record = o.out / f'demo_maze_{o.layout}_ss.mcap' if o.record else None
    maze_runs = [Run('maze', 'maze_ss', True, o.episodes), Run('maze', 'maze_rl', False,
                                                               o.episodes)]
    lander_runs = ([Run('lander', 'lander_ss', True, o.lander_episodes),
                    Run('lander', 'lander_rl', False, o.lander_episodes)]
                   if o.lander_episodes > 0 else [])
    model = lander_model()
    print(f'maze: {maze_text(o)}', flush=True)
    if lander_runs:
        print(f'lander: {lander_text(o, model)}', flush=True)
    settings = graph_settings(maze_runs + lander_runs, o, model)
    ok, codes = run_graphs(maze_runs + lander_runs, settings, o, record)
    summaries = [summarize('maze', maze_runs[0], maze_runs[1], maze_text(o))]
    if lander_runs:
        summaries.append(summarize('lander', lander_runs[0], lander_runs[1],
                                   lander_text(o, model))
                         + '\n' + twin_check(lander_runs, settings))
        summaries.append(lander_comparison(o.lander_episodes, o.seed, model))
    print()
    print('\n\n'.join(summaries))
    if record is not None:
        text, whole = recording_summary(record, maze_runs[0].namespace)
        print(text)
        ok &= whole
    bad = [c for c in codes if c not in (0, -signal.SIGINT)]
    if bad:
        print(f'note: {len(bad)} node process(es) exited with codes {bad}; logs in {o.out}')
    print(f'demo {"finished" if ok else "FAILED"} in {time.monotonic() - begin:.1f} s')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
