"""The end-to-end demo: ``selfstab demo [--quick]`` (``make demo``, ``make demo ARGS=--quick``).

Starts the graph of a robot stack on loopback, as separate processes (what ``ros2 run`` would
start): sim bridge (PyBullet, lock-step) -> ``state`` -> policy -> ``nominal_cmd`` ->
supervisor (``trigger: paired``) -> ``cmd`` -> sim bridge, plus the MCAP recorder on the
supervised maze run. Each world runs twice at once, in two namespaces and with the same seed:
``ss`` with the supervisor on (RL + SS) and ``rl`` with it disabled (``enabled: false``, pure
passthrough: RL only). The summary is computed from the topics alone (``episodes``,
``perturbations``, ``supervisor_events``): perturbations, recoveries, recovery time against the
extent, episode scores, side by side. It sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
ROS domain of its own before anything touches DDS.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from selfstab_ros import resources
from selfstab_ros.core.excursions import Excursion
from selfstab_ros.core.excursions import summarize as summarize_excursions
from selfstab_ros.ros.network import confine
from sim_bridge.args import domain_arg
from sim_bridge.lander_strategies import OVERRIDES
from sim_bridge.twin import GraphSetting


@functools.cache
def config_dir() -> Path:
    """The shipped ``config/`` folder, looked up (:func:`selfstab_ros.resources.find`) on use.

    Its parent (the checkout, or the share when installed) is the processes' cwd.
    """
    return resources.find('config')


#: what each world's nodes run with beyond their YAML and defaults; the headers print these.
POLICY = {'maze': 'qtable', 'lander': 'heuristic'}
SUPERVISOR_YAML = {'maze': 'supervisor_grid.yaml', 'lander': 'supervisor_lander.yaml'}
# A slow watchdog: in paired mode it stops at once when state 0 has come but its nominal not
# yet, and that stop would answer state 0 in place of the paired command.
SUPERVISOR = {'trigger': 'paired', 'state_timeout': 10.0, 'nominal_timeout': 10.0,
              'rate_hz': 1.0}
#: The lander supervisor's strategy and model, chosen by `python -m sim_bridge.twin_eval`
#: (docs/lander.md, "The node over DDS and the in-process evaluation"): on the twin of this graph
#: (200 paired episodes) greedy with nu 8 costs 50 (shipped model) to 96 (the 10-episode
#: recording) points against RL-only, significantly; plan-mi on the shipped model is the one
#: strategy not worse (+2.7, CI -6.2..+12.3).
LANDER_STRATEGY = 'plan-mi'
LANDER_SUPERVISOR = dict(OVERRIDES[LANDER_STRATEGY])
MAZE_BRIDGE = {'perturb_max': 6}
LANDER_BRIDGE = {'perturb_prob': 0.02, 'perturb_at_step': 20, 'demand_impulse': 20.0}


def lander_model() -> Path:
    """The model file the demo's lander supervisor loads: the shipped PyBullet model."""
    return config_dir() / 'models' / 'lander_bullet_safety.npz'


def supervisor_settings(world: str) -> dict[str, Any]:
    """Return the supervisor parameters a run of ``world`` gets: its YAML and the overrides."""
    import yaml

    with open(config_dir() / SUPERVISOR_YAML[world], encoding='utf-8') as f:
        params = dict(yaml.safe_load(f)['/**']['ros__parameters'])
    params.update(SUPERVISOR)
    if world == 'lander':
        params.update(LANDER_SUPERVISOR)
    return params


def lander_lambda() -> float:
    """Return lambda of the lander's Z, |x| <= lambda, as the supervisor's YAML sets it."""
    return float(supervisor_settings('lander')['safe_high'][0])


@dataclass
class Run:
    """One graph (bridge, policy, supervisor) in its own namespace, and what it published."""

    world: str
    namespace: str
    supervised: bool
    episodes: int
    procs: list[subprocess.Popen] = field(default_factory=list)
    results: list[dict[str, Any]] = field(default_factory=list)
    perturbations: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    states: int = 0
    started: float = 0.0
    finished: float = 0.0
    reported: int = 0
    recorded: bool = False
    #: with ``Watch(steps=True)``: (source timestamp ns, value) of every state and cmd
    state_log: list[tuple[int, list[float]]] = field(default_factory=list)
    cmd_log: list[tuple[int, int]] = field(default_factory=list)

    @property
    def label(self) -> str:
        """E.g. ``maze RL + SS``."""
        return f'{self.world} {"RL + SS" if self.supervised else "RL only"}'

    @property
    def done(self) -> bool:
        """All episodes reported."""
        return len(self.results) >= self.episodes


# --- processes ----------------------------------------------------------------------------


def _start(module: str, args: list[str], log: Path) -> subprocess.Popen:
    # Like the console script ``ros2 run`` starts: import the module, call its main().
    out = open(log, 'wb')  # noqa: SIM115 -- the child owns it; closed right after
    proc = subprocess.Popen([sys.executable, '-c', f'from {module} import main; main()',
                             '--ros-args', *args], cwd=config_dir().parent,
                            env=dict(os.environ), stdout=out, stderr=subprocess.STDOUT)
    out.close()
    proc.log = log  # type: ignore[attr-defined]
    return proc


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def _params(values: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for key, value in values.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out += ['-p', f'{key}:={text}']
    return out


def node_parameters(run: Run, *, seed: int, layout: str, model: Path | None,
                    strategy: str | None = None) -> GraphSetting:
    """Return the parameters each node of one run gets (the processes and the twin alike).

    The bridge's lambda and perturbations are the world's (``LANDER_BRIDGE``, ``MAZE_BRIDGE``
    with the maze's perturbation probability left to the caller), ``max_episodes`` the run's.
    ``strategy``: the lander supervisor runs this one of ``OVERRIDES`` instead of
    ``LANDER_STRATEGY``.
    """
    policy = {'world': run.world, 'layout': layout, 'seed': seed, 'policy': POLICY[run.world]}
    sup: dict[str, Any] = {**SUPERVISOR, 'enabled': run.supervised}
    if run.world == 'maze':
        sup['model_path'] = str(config_dir() / 'models' / f'maze_{layout}_model.npz')
        extra: dict[str, Any] = dict(MAZE_BRIDGE)
    else:
        chosen = LANDER_SUPERVISOR if strategy is None else OVERRIDES[strategy]
        sup.update({'model_path': str(model), **chosen})
        extra = {**LANDER_BRIDGE, 'safe_x': lander_lambda()}
    bridge = {'world': run.world, 'layout': layout, 'seed': seed, 'max_episodes': run.episodes,
              **extra}
    return GraphSetting(bridge, policy, config_dir() / SUPERVISOR_YAML[run.world], sup)


#: The types of the topics the recorder would otherwise learn from the graph (both worlds).
RECORDED_TYPES = ('state=std_msgs/msg/Float64MultiArray', 'nominal_cmd=std_msgs/msg/Int32',
                  'cmd=std_msgs/msg/Int32')


def start_graph(run: Run, setting: GraphSetting, *, logs: Path, record: Path | None) -> None:
    """Start the policy, the supervisor (and the recorder) of one run; the bridge comes later."""
    ns = ['-r', f'__ns:=/{run.namespace}']
    tag = f'{run.world}_{run.namespace}'
    run.procs.append(_start('sim_bridge.policy_node', ns + _params(dict(setting.policy)),
                            logs / f'{tag}_policy.log'))
    run.procs.append(_start('selfstab_ros.ros.supervisor_node',
                            ['--params-file', str(setting.supervisor_file)] + ns
                            + _params(dict(setting.supervisor)),
                            logs / f'{tag}_supervisor.log'))
    if record is not None:
        from selfstab_ros.ros.recorder import DEFAULT_TYPES
        # Every type given, so the recorder subscribes to all its topics when it starts, not
        # when a graph poll (every 0.5 s) first shows it each topic's publisher.
        types = [*DEFAULT_TYPES, *RECORDED_TYPES]
        run.procs.append(_start('selfstab_ros.ros.recorder', ns + _params(
            {'output': str(record), 'types': types}), logs / f'{tag}_recorder.log'))
        run.recorded = True


def start_bridge(run: Run, setting: GraphSetting, *, logs: Path) -> None:
    """Start the sim bridge of one run (once its supervisor is active)."""
    subscribers = 3 + (1 if run.recorded else 0)  # policy, supervisor, this demo (+ recorder)
    bridge = {**setting.bridge, 'wait_for_subscribers': subscribers}
    run.procs.append(_start('sim_bridge.bridge_node', ['-r', f'__ns:=/{run.namespace}']
                            + _params(bridge), logs / f'{run.world}_{run.namespace}_bridge.log'))
    run.started = time.monotonic()


# --- watching -----------------------------------------------------------------------------


class Watch:
    """The demo's own node: subscribes to every run's reports."""

    def __init__(self, runs: Sequence[Run], *, steps: bool = False) -> None:
        """Create the node and its subscriptions (before the runs start).

        ``steps``: also log every state and cmd with its source timestamp (``Run.state_log``,
        ``Run.cmd_log``), to compare a run step by step.
        """
        import json

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, Int32, String

        rclpy.init()
        self.node = Node('selfstab_demo')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        def add(target: list[dict[str, Any]], topic: str) -> None:
            self.node.create_subscription(
                String, topic, lambda m, t=target: t.append(json.loads(m.data)), qos)

        for run in runs:
            add(run.results, f'/{run.namespace}/episodes')
            add(run.perturbations, f'/{run.namespace}/perturbations')
            add(run.events, f'/{run.namespace}/supervisor_events')

            def count(msg: Any, info: Any, r: Run = run) -> None:
                r.states += 1
                if steps:
                    r.state_log.append((_source_ns(info), list(msg.data)))
            self.node.create_subscription(Float64MultiArray, f'/{run.namespace}/state', count,
                                          qos)
            if steps:
                def cmd(msg: Any, info: Any, r: Run = run) -> None:
                    r.cmd_log.append((_source_ns(info), int(msg.data)))
                self.node.create_subscription(Int32, f'/{run.namespace}/cmd', cmd, qos)

    def wait_active(self, runs: Sequence[Run], timeout: float) -> list[Run]:
        """Wait until every run's supervisor is in the lifecycle state active.

        Returns the runs whose supervisor did not get there in time. Starting the bridges only
        then keeps a run deterministic: no early state meets an unconfigured supervisor.
        """
        from lifecycle_msgs.srv import GetState

        from selfstab_ros.ros.call import await_answer

        def spin_once() -> None:
            self.executor.spin_once(timeout_sec=0.02)

        deadline = time.monotonic() + timeout
        late = []
        for run in runs:  # one after the other: each had the whole start-up to get there
            client = self.node.create_client(GetState, f'/{run.namespace}/supervisor/get_state')
            active = False
            while not active and time.monotonic() < deadline:
                if client.service_is_ready():
                    # an answer lost right after discovery is asked for again (tools/call.py)
                    answer = await_answer(client, GetState.Request(), spin_once, deadline)
                    active = answer is not None and answer.current_state.label == 'active'
                if not active:
                    self.spin(0.1)
            self.node.destroy_client(client)
            if not active:
                late.append(run)
        return late

    def spin(self, seconds: float) -> None:
        """Process callbacks for a while."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        """Destroy the node."""
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown()


def _source_ns(info: Any) -> int:
    """The source timestamp of a received message (rclpy's MessageInfo)."""
    return int(info.get('source_timestamp', 0)) if isinstance(info, dict) else 0


def run_world(runs: list[Run], watch: Watch, timeout: float) -> bool:
    """Wait for every run's episodes, printing progress; return whether all finished."""
    deadline = time.monotonic() + timeout
    while not all(r.done for r in runs):
        watch.spin(0.2)
        for run in runs:
            if run.done and not run.finished:
                run.finished = time.monotonic()
            step = max(1, run.episodes // 5)
            if len(run.results) >= run.reported + step or (run.done and run.reported <
                                                          run.episodes):
                run.reported = len(run.results)
                scores = [r['score'] for r in run.results]
                print(f'  [{run.label:16}] {len(run.results):4d}/{run.episodes} episodes, '
                      f'{run.states:6d} states, mean score {statistics.fmean(scores):8.1f}, '
                      f'{time.monotonic() - run.started:5.1f} s', flush=True)
            dead = [p for p in run.procs if p.poll() is not None]
            if dead:
                print(f'  [{run.label}] a process exited early (code {dead[0].returncode}); '
                      f'its log {dead[0].log}:', flush=True)  # type: ignore[attr-defined]
                print(Path(dead[0].log).read_text(errors='replace')[-2000:])  # type: ignore
                return False
        if time.monotonic() > deadline:
            print(f'  timed out after {timeout:.0f} s', flush=True)
            return False
    watch.spin(0.5)  # the last perturbation and supervisor reports
    return True


# --- summary ------------------------------------------------------------------------------


def _all_excursions(run: Run) -> list[Excursion]:
    return [Excursion.from_dict(x) for r in run.results for x in r['excursions']]


def _pushed(run: Run) -> list[Excursion]:
    return [x for x in _all_excursions(run) if x.perturbed and x.extent > 0]


def _rate(xs: list[Excursion]) -> str:
    stats = summarize_excursions(x for x in xs if x.ended != 'superseded')
    if not stats.count:
        return 'n/a'
    return f'{stats.recovered}/{stats.count} ({100.0 * stats.recovered_share:.0f}%)'


def _scores(run: Run) -> str:
    s = [r['score'] for r in run.results]
    if not s:
        return 'n/a'
    std = statistics.pstdev(s) if len(s) > 1 else 0.0
    return f'{statistics.fmean(s):.1f} +- {std:.1f} [{min(s):.0f}, {max(s):.0f}]'


#: Why the supervisor stops before its first state: not active yet, or no state yet. Its one
#: start-up stop event goes out while the demo's subscriber may still be being discovered, so
#: the demo sees it or not; the summary counts only the stops once states flow.
STARTUP_STOP_REASONS = ('unconfigured', 'inactive: configured', 'no state received yet')


def running_stops(events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return the supervisor's stop events after its first state (not the start-up stop)."""
    return [e for e in events
            if e['kind'] == 'stop' and not str(e['reason']).startswith(STARTUP_STOP_REASONS)]


def summarize(world: str, ss: Run, rl: Run, describe: str) -> str:
    """Return the side-by-side summary of one world, from the reports the runs received."""
    lines = [f'== {world}: {describe}', f'{"":34}{"RL + SS":>31}{"RL only":>31}']

    def row(name: str, a: Any, b: Any) -> None:
        lines.append(f'{name:34}{str(a):>31}{str(b):>31}')

    row('episodes', len(ss.results), len(rl.results))
    row('score mean +- std [min, max]', _scores(ss), _scores(rl))
    outcomes = sorted(set(Counter(r['outcome'] for r in ss.results + rl.results)))
    for o in outcomes:
        row(f'  outcome {o}', sum(r['outcome'] == o for r in ss.results),
            sum(r['outcome'] == o for r in rl.results))
    row('perturbations', len(ss.perturbations), len(rl.perturbations))
    if world == 'maze':
        row('  into the unsafe ring', sum(p['legitimate'] and p['extent'] > 0
                                          for p in ss.perturbations),
            sum(p['legitimate'] and p['extent'] > 0 for p in rl.perturbations))
        row('  off the grid', sum(not p['legitimate'] for p in ss.perturbations),
            sum(not p['legitimate'] for p in rl.perturbations))
        row('recovered (excl. re-pushed)', _rate(_pushed(ss)), _rate(_pushed(rl)))
        def equal(run: Run) -> str:
            back = [x for x in _pushed(run) if x.recovered]
            return f'{sum(x.steps == x.extent for x in back)}/{len(back)}'
        row('recovery time == extent', equal(ss), equal(rl))
        lines.append('recovery time (steps) by extent, mean over recoveries (count):')
        by: dict[str, dict[int, list[int]]] = {'ss': defaultdict(list), 'rl': defaultdict(list)}
        for key, run in (('ss', ss), ('rl', rl)):
            for x in _pushed(run):
                if x.recovered:
                    by[key][int(x.extent)].append(x.steps)
        for extent in sorted(set(by['ss']) | set(by['rl'])):
            cells = []
            for key in ('ss', 'rl'):
                t = by[key].get(extent, [])
                cells.append(f'{statistics.fmean(t):.1f} ({len(t)})' if t else '-')
            row(f'  extent {extent}', *cells)
    else:
        row('excursions outside |x| <= lambda', len(_all_excursions(ss)),
            len(_all_excursions(rl)))
        row('  back inside (excl. re-pushed)', _rate(_all_excursions(ss)),
            _rate(_all_excursions(rl)))

        def mean_back(run: Run) -> str:
            t = summarize_excursions(_all_excursions(run)).mean_recovery
            return '-' if math.isnan(t) else f'{t:.1f}'
        row('  mean steps outside, when back', mean_back(ss), mean_back(rl))
    ended = [e for e in ss.events if e['kind'] == 'ended']
    row('supervisor: recoveries ended', len(ended), '(disabled)')
    row('supervisor: nudges', sum(int(e.get('nudges') or 0) for e in ended), '(disabled)')
    row('supervisor: stops after 1st state', len(running_stops(ss.events)), '(disabled)')
    for run in (ss, rl):
        took = (run.finished or time.monotonic()) - run.started
        lines.append(f'{run.label}: {run.states} states in {took:.1f} s '
                     f'({run.states / max(took, 1e-9):.0f} steps/s over DDS, lock-step)')
    return '\n'.join(lines)


#: Topics every finished run carries messages on: a recording without one of them missed it.
ALWAYS_RECORDED = ('state', 'nominal_cmd', 'cmd', 'episodes')


def recording_summary(path: Path, namespace: str = '') -> tuple[str, bool]:
    """Describe the MCAP file the recorder wrote; return the text and whether it is whole.

    Whole: readable, complete, and with messages on every topic of :data:`ALWAYS_RECORDED`
    under ``namespace`` (a recorder that never heard a publisher is said so, not passed off).
    """
    try:
        from selfstab_ros.recording.reader import open_recording

        rec = open_recording(path)
        list(rec.messages())
        report = rec.report
        topics = ', '.join(f'{t} {n}' for t, n in sorted(report.per_topic.items()))
        text = (f'recorded {report.messages} messages to {path} '
                f'({"complete" if report.complete else "incomplete"}): {topics}')
        names = (f'/{namespace}/{t}' if namespace else t for t in ALWAYS_RECORDED)
        missing = [t for t in names if not report.per_topic.get(t)]
        if missing:
            text += (f'\nrecording: no message on {", ".join(missing)}: the recorder did not '
                     'hear their publishers (see its log)')
        return text, bool(report.complete) and not missing
    except Exception as exc:  # noqa: BLE001 -- a report, never a crash of the demo
        return f'recording {path}: not readable ({exc})', False


# --- main ---------------------------------------------------------------------------------


def lander_model_path(out: Path, *, seed: int = 0, record: bool = False,
                      progress: Any = None) -> Path:
    """Return the model file the lander supervisor loads.

    ``lander_model()`` (the shipped PyBullet model and its 20 000 stored transitions), or with
    ``record`` a model recorded into ``out`` from 10 heuristic episodes (the demo's model until
    issue 13).
    """
    if not record:
        return lander_model()
    from sim_bridge.lander_recording import record_lander_model

    safety = record_lander_model(10, seed=seed, progress=progress)
    path = safety.save(out / 'lander_pybullet_model.npz')
    print(f'  {int(safety.omega.transitions.sum())} transitions, |Psi| {len(safety.visited)} '
          f'-> {path}', flush=True)
    return Path(path)


def lander_comparison(episodes: int, seed: int, model: Path) -> str:
    """Return RL-only vs greedy vs plan vs plan-mi on the twin of the deployed lander graph.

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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='selfstab demo', description=__doc__.split('\n\n')[0])
    p.add_argument('--quick', action='store_true', help='a short run (about 30 s)')
    p.add_argument('--episodes', type=int, help='maze episodes per run (default 50 quick, 1000)')
    p.add_argument('--lander-episodes', type=int,
                   help='lander episodes per run (default 2 quick, 20; 0 skips the lander)')
    p.add_argument('--layout', default='open', help='maze layout: open or walls')
    p.add_argument('--perturb-prob', type=float, default=0.05,
                   help='maze perturbation probability per step (paper: 0.05)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--domain-id', type=domain_arg,
                   help='ROS domain, 0..101 (default: one from the pid)')
    p.add_argument('--out', type=Path, help='directory for logs and the MCAP recording')
    p.add_argument('--no-record', action='store_true', help='do not start the recorder')
    p.add_argument('--record-lander-model', action='store_true',
                   help='supervise the lander with a model recorded from 10 heuristic '
                   'episodes (before issue 13) instead of the shipped one')
    p.add_argument('--timeout', type=float, default=900.0, help='seconds at most')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit code (0 when every run finished)."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    domain = confine(args.domain_id)
    episodes = args.episodes or (50 if args.quick else 1000)
    lander_episodes = (args.lander_episodes if args.lander_episodes is not None
                       else (2 if args.quick else 20))
    out = args.out or Path(tempfile.mkdtemp(prefix='selfstab_demo_'))
    out.mkdir(parents=True, exist_ok=True)
    begin = time.monotonic()
    print(f'selfstab demo: loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), '
          f'ROS_DOMAIN_ID={domain}; logs in {out}', flush=True)
    record = None if args.no_record else out / f'demo_maze_{args.layout}_ss.mcap'
    summaries: list[str] = []
    ok = True

    maze_runs = [Run('maze', 'maze_ss', True, episodes), Run('maze', 'maze_rl', False, episodes)]
    lander_runs = ([Run('lander', 'lander_ss', True, lander_episodes),
                    Run('lander', 'lander_rl', False, lander_episodes)]
                   if lander_episodes > 0 else [])
    model = None
    if lander_runs and args.record_lander_model:
        print('recording the lander model (Omega, Psi) with the heuristic on the PyBullet '
              'lander:', flush=True)

        tty = sys.stdout.isatty()

        def progress(done: int, total: int) -> None:
            bar = '#' * (20 * done // total)
            if tty:
                print(f'\r  [{bar:20}] {done}/{total} episodes', end='', flush=True)
            elif done == total or done % max(1, total // 4) == 0:
                print(f'  [{bar:20}] {done}/{total} episodes', flush=True)
        model = lander_model_path(out, seed=args.seed, record=True, progress=progress)
        if tty:
            print()
    elif lander_runs:
        model = lander_model_path(out)

    watch = Watch(maze_runs + lander_runs)
    codes: list[int] = []
    try:
        maze_sup, lander_sup = supervisor_settings('maze'), supervisor_settings('lander')
        maze_text = (f'layout {args.layout}, p = {args.perturb_prob} per step, pushes of '
                     f'1-{MAZE_BRIDGE["perturb_max"]} cells (physical impulses), '
                     f'{maze_sup["strategy"]} nudges, {episodes} episodes per run, seed '
                     f'{args.seed}, {POLICY["maze"]} policy')
        lander_text = (f'lambda = {lander_lambda()}, nu = {lander_sup["nudge_period"]}, '
                       f'{LANDER_STRATEGY} nudges, model {Path(str(model)).name}; a '
                       f'{LANDER_BRIDGE["demand_impulse"]:g}'
                       f' N s shove at step {LANDER_BRIDGE["perturb_at_step"]} of every '
                       f'episode, random shoves and gusts (p = {LANDER_BRIDGE["perturb_prob"]} '
                       f'per step); {lander_episodes} episodes per run, {POLICY["lander"]} '
                       f'policy')
        print(f'maze: {maze_text}', flush=True)
        if lander_runs:
            print(f'lander: {lander_text}', flush=True)
        runs = maze_runs + lander_runs
        settings = {}
        for run in runs:
            settings[run.namespace] = setting = node_parameters(
                run, seed=args.seed, layout=args.layout, model=model)
            if run.world == 'maze':
                settings[run.namespace] = setting = setting.with_bridge(
                    perturb_prob=args.perturb_prob)
            start_graph(run, setting, logs=out, record=record if run is maze_runs[0] else None)
        print(f'started policy and supervisor{" and recorder" if record else ""} of '
              f'{len(runs)} runs; waiting for the supervisors to be active', flush=True)
        late = watch.wait_active(runs, 90.0)
        if late:
            print(f'  supervisors not active after 90 s: {[r.namespace for r in late]}; '
                  f'starting anyway', flush=True)
        for run in runs:
            start_bridge(run, settings[run.namespace], logs=out)
        print(f'started the {len(runs)} sim bridges; episodes:', flush=True)
        ok &= run_world(maze_runs + lander_runs, watch, args.timeout)
        codes = [_stop(p) for r in maze_runs + lander_runs for p in r.procs]
        summaries.append(summarize('maze', maze_runs[0], maze_runs[1], maze_text))
        if lander_runs:
            summaries.append(summarize('lander', lander_runs[0], lander_runs[1], lander_text)
                             + '\n' + twin_check(lander_runs, settings))
    finally:
        for run in maze_runs + lander_runs:
            for proc in run.procs:
                _stop(proc)
        watch.close()
    if lander_runs:
        summaries.append(lander_comparison(lander_episodes, args.seed, Path(model)))
    print()
    print('\n\n'.join(summaries))
    if record is not None:
        text, whole = recording_summary(record, maze_runs[0].namespace)
        print(text)
        ok &= whole
    bad = [c for c in codes if c not in (0, -signal.SIGINT)]
    if bad:
        print(f'note: {len(bad)} node process(es) exited with codes {bad}; logs in {out}')
    took = time.monotonic() - begin
    print(f'demo {"finished" if ok else "FAILED"} in {took:.1f} s')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
