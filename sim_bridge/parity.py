"""Parity of the deployed graph over DDS and its in-process twin.

``python -m sim_bridge.parity [--episodes K] [--strategy
deployed|greedy|plan|plan-mi|shield] [--model FILE] [--domain-id N]``
runs K lander episodes through the real graph, as ``make demo`` starts it (the lock-step bridge,
the policy and the supervisor as separate processes on loopback DDS, one run supervised and one
RL-only), and the same K episodes through :mod:`sim_bridge.twin`, then compares them: every
episode report (score, outcome, steps, excursions, perturbations, recoveries, final command),
every state and every command in order, the perturbation reports and the supervisor's recovery
events. It prints what differs (nothing, when the twin is the graph) and exits 1 if anything does.

Per-step logs come from the demo's own watcher with the messages' source timestamps: the command
answering state k is the one published between state k and state k + 1, the bridge's lock-step
rule; a state answered by no command or by two is reported.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from selfstab_ros.commandline import Parser, positive
from selfstab_ros.ros.network import GRAPH_DOMAIN_ENV, confine
from sim_bridge import graph
from sim_bridge.args import domain_arg
from sim_bridge.lander_strategies import OVERRIDES
from sim_bridge.twin import GraphSetting, TwinRun
from sim_bridge.twin import run as run_twin
from sim_bridge.watch import Watch, run_world

#: The strategies one can check (``deployed``: the demo's own supervisor settings).
STRATEGIES: dict[str, dict[str, Any]] = {'deployed': {}, **{
    k: v for k, v in OVERRIDES.items() if k != 'rl-only'}}
_REPORT_KEYS = ('seq', 'stamp')


def _plain(value: Any) -> Any:
    """The value as it comes back from the topics' JSON."""
    return json.loads(json.dumps(value, sort_keys=True))


def _strip(reports: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [_plain({k: v for k, v in r.items() if k not in _REPORT_KEYS}) for r in reports]


def align(state_log: Sequence[tuple[int, list[float]]],
          cmd_log: Sequence[tuple[int, int]]) -> tuple[list[list[float]], list[int], list[str]]:
    """Pair each state with the command published after it and before the next state.

    Returns the states, one command per state (the first in its interval; -10**9 when none)
    and what broke the lock-step rule. Commands before the first state (the watchdog's stops
    while no state has come) answer nothing and are dropped.
    """
    states = sorted(state_log, key=lambda s: s[0])
    cmds = sorted(cmd_log, key=lambda c: c[0])
    out: list[int] = []
    problems: list[str] = []
    j = 0
    for i, (stamp, _) in enumerate(states):
        while j < len(cmds) and cmds[j][0] < stamp:
            j += 1
        end = states[i + 1][0] if i + 1 < len(states) else None
        answers = []
        while j < len(cmds) and (end is None or cmds[j][0] < end):
            answers.append(cmds[j][1])
            j += 1
            if end is None:
                break
        if not answers:
            problems.append(f'state {i} answered by no command')
            out.append(-10**9)
        else:
            if len(answers) > 1:
                problems.append(f'state {i} answered by {len(answers)} commands {answers}')
            out.append(answers[0])
    return [s for _, s in states], out, problems


def dds_runs(settings: dict[str, GraphSetting], *, logs: Path, timeout: float = 600.0
             ) -> tuple[dict[str, TwinRun], list[str]]:
    """Run each setting (namespace -> setting) as the demo runs it over DDS; return the logs.

    The caller sets ``ROS_DOMAIN_ID``; discovery stays on loopback. Returns per namespace what
    the topics carried, and the lock-step problems seen (and a run that did not finish).
    """
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    runs = [graph.Run(str(s.bridge['world']), ns, bool(s.supervisor.get('enabled', True)),
                      int(s.bridge['max_episodes'])) for ns, s in settings.items()]
    watch = Watch(runs, steps=True)
    problems: list[str] = []
    try:
        for run in runs:
            graph.start_graph(run, settings[run.namespace], logs=logs, record=None)
        late = watch.wait_active(runs, 90.0)
        problems += [f'{r.namespace}: supervisor not active after 90 s' for r in late]
        for run in runs:
            graph.start_bridge(run, settings[run.namespace], logs=logs)
        if not run_world(runs, watch, timeout):
            problems.append('the DDS runs did not finish')
    finally:
        for run in runs:
            for proc in run.procs:
                graph.stop_process(proc)
        watch.close()
    out = {}
    for run in runs:
        states, cmds, broken = align(run.state_log, run.cmd_log)
        problems += [f'{run.namespace}: {p}' for p in broken]
        out[run.namespace] = TwinRun(_strip(run.results), _strip(run.perturbations),
                                     _strip(run.events), states, cmds)
    return out, problems


_RECOVERY = ('started', 'ended', 'aborted')


def compare(dds: TwinRun, twin: TwinRun) -> list[str]:
    """Return what differs between a DDS run and a twin run (empty: identical)."""
    diffs: list[str] = []
    a, b = _strip(dds.episodes), _strip(twin.episodes)
    if len(a) != len(b):
        diffs.append(f'{len(a)} episodes over DDS, {len(b)} in the twin')
    for i, (x, y) in enumerate(zip(a, b)):
        keys = sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))
        if keys:
            diffs.append(f'episode {i}: ' + ', '.join(
                f'{k} {x.get(k)!r} (DDS) vs {y.get(k)!r} (twin)' for k in keys
                if k != 'excursions') + (' excursions differ' if 'excursions' in keys else ''))
    for what, u, v in (('states', dds.states, twin.states), ('commands', dds.cmds, twin.cmds)):
        if len(u) != len(v):
            diffs.append(f'{len(u)} {what} over DDS, {len(v)} in the twin')
        first = next((i for i, (p, q) in enumerate(zip(u, v)) if p != q), None)
        if first is not None:
            diffs.append(f'{what} differ first at step {first}: {u[first]} (DDS) vs '
                         f'{v[first]} (twin)')
    if _strip(dds.perturbations) != _strip(twin.perturbations):
        diffs.append('perturbation reports differ')
    ev_a = [e for e in _strip(dds.events) if e['kind'] in _RECOVERY]
    ev_b = [e for e in _strip(twin.events) if e['kind'] in _RECOVERY]
    if ev_a != ev_b:
        diffs.append(f'recovery events differ ({len(ev_a)} over DDS, {len(ev_b)} in the twin)')
    return diffs


def settings_for(episodes: int, strategy: str, model: Path, *, seed: int = 0,
                 max_steps: int = 0) -> dict[str, GraphSetting]:
    """Return the demo's lander settings (``lander_ss`` and ``lander_rl``) for a check."""
    out = {}
    for ns, supervised in (('lander_ss', True), ('lander_rl', False)):
        run = graph.Run('lander', ns, supervised, episodes)
        s = graph.node_parameters(run, seed=seed, layout='open', model=model,
                                 strategy=None if strategy == 'deployed' else strategy)
        if max_steps:
            s = s.with_bridge(max_steps=max_steps)
        out[ns] = s
    return out


def check(settings: dict[str, GraphSetting], *, logs: Path, timeout: float = 600.0
          ) -> tuple[dict[str, list[str]], dict[str, TwinRun], dict[str, TwinRun]]:
    """Run the settings over DDS and in the twin; return the differences per namespace.

    The lock-step problems of the DDS runs are listed under ``dds``.
    """
    dds, problems = dds_runs(settings, logs=logs, timeout=timeout)
    twins = {ns: run_twin(s, record_steps=True) for ns, s in settings.items()}
    diffs = {ns: compare(dds[ns], twins[ns]) for ns in settings}
    diffs['dds'] = problems
    return diffs, dds, twins


def parser() -> Parser:
    """The options of ``python -m sim_bridge.parity``."""
    p = Parser('python -m sim_bridge.parity', __doc__, paragraphs=1)
    p.add_argument('--episodes', type=positive, default=5, help='lander episodes per run')
    p.add_argument('--strategy', choices=sorted(STRATEGIES), default='deployed',
                   help="the supervisor's strategy (deployed: the demo's own settings)")
    p.add_argument('--model', type=Path, help="the supervisor's model (default: the demo's "
                   'model_path)')
    p.add_argument('--max-steps', type=int, default=0, help='episode limit (0: 1000)')
    p.add_argument('--seed', type=int, default=0, help='seed of every node')
    p.add_argument('--domain-id', type=domain_arg,
                   help='ROS domain, 0..101 (default: ROS_DOMAIN_ID, else one from the pid)')
    p.add_argument('--out', type=Path,
                   help='directory for the logs (default: a new temporary one)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Check parity; print the per-episode table and the differences; 0 when identical."""
    args = parser().parse_args(argv)
    confine(args.domain_id, env=GRAPH_DOMAIN_ENV)
    out = args.out or Path(tempfile.mkdtemp(prefix='selfstab_parity_'))
    out.mkdir(parents=True, exist_ok=True)
    model = args.model or graph.lander_model()
    settings = settings_for(args.episodes, args.strategy, model, seed=args.seed,
                            max_steps=args.max_steps)
    began = time.monotonic()
    diffs, dds, twins = check(settings, logs=out)
    print(f'{args.episodes} lander episodes per run, strategy {args.strategy}, model {model}; '
          f'{time.monotonic() - began:.0f} s; logs in {out}')
    print('| run | episode | outcome | steps | score DDS | score twin | excursions |')
    print('|---|---|---|---|---|---|---|')
    for ns in settings:
        for i, (x, y) in enumerate(zip(dds[ns].episodes, twins[ns].episodes)):
            print(f'| {ns} | {i} | {x["outcome"]} / {y["outcome"]} | {x["steps"]} / '
                  f'{y["steps"]} | {x["score"]:.3f} | {y["score"]:.3f} | '
                  f'{len(x["excursions"])} / {len(y["excursions"])} |')
        print(f'{ns}: {len(dds[ns].states)} states and {len(dds[ns].cmds)} commands over DDS, '
              f'{len(twins[ns].states)} / {len(twins[ns].cmds)} in the twin')
    bad = {k: v for k, v in diffs.items() if v}
    for key, lines in bad.items():
        print(f'{key}: ' + '; '.join(lines[:10]))
    print('parity: identical' if not bad else 'parity: DIFFERENT')
    return 0 if not bad else 1


if __name__ == '__main__':
    sys.exit(main())
