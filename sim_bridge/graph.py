"""The deployed graph of the demo: its settings and its processes, one module for every user.

``selfstab demo``, the parity check (:mod:`sim_bridge.parity`) and the twin evaluation
(:mod:`sim_bridge.twin_eval`) run the same graph: sim bridge (PyBullet, lock-step) -> ``state``
-> policy -> ``nominal_cmd`` -> supervisor (``trigger: paired``) -> ``cmd`` -> sim bridge, each
node a process as ``ros2 run`` starts it, in a namespace per run, with the MCAP recorder
beside one of them. Here are the parameters each node gets (:func:`node_parameters`, the
processes and the in-process twin alike) and the starting and stopping of the processes;
:mod:`sim_bridge.watch` follows the runs.
"""
from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from selfstab_ros import resources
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
#: The lander supervisor's strategy, chosen by ``python -m sim_bridge.twin_eval --strategies
#: plan-mi shield`` (docs/lander.md, "The node over DDS and the in-process evaluation"): on the
#: twin of this graph (200 paired episodes) the shield scores +1.2 (CI -16.3..+18.7) against
#: RL-only with 18.5% crashes (RL-only 20.5%), plan-mi -11.3 (-26.2..+2.2) with 22.5%.
LANDER_STRATEGY = 'shield'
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


def start_process(module: str, args: list[str], log: Path) -> subprocess.Popen:
    """Start ``module``'s ``main()`` with ROS arguments, as its console script runs it."""
    out = open(log, 'wb')  # noqa: SIM115 -- the child owns it; closed right after
    proc = subprocess.Popen([sys.executable, '-c', f'from {module} import main; main()',
                             '--ros-args', *args], cwd=config_dir().parent,
                            env=dict(os.environ), stdout=out, stderr=subprocess.STDOUT)
    out.close()
    proc.log = log  # type: ignore[attr-defined]
    return proc


def stop_process(proc: subprocess.Popen) -> int:
    """Interrupt like Ctrl-C; kill if it does not exit in 15 s; return its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def parameter_rules(values: dict[str, Any]) -> list[str]:
    """``-p name:=value`` arguments of ``values`` (booleans as ``true``/``false``)."""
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
    run.procs.append(start_process('sim_bridge.policy_node',
                                   ns + parameter_rules(dict(setting.policy)),
                                   logs / f'{tag}_policy.log'))
    run.procs.append(start_process('selfstab_ros.ros.supervisor_node',
                                   ['--params-file', str(setting.supervisor_file)] + ns
                                   + parameter_rules(dict(setting.supervisor)),
                                   logs / f'{tag}_supervisor.log'))
    if record is not None:
        from selfstab_ros.ros.recorder import DEFAULT_TYPES
        # Every type given, so the recorder subscribes to all its topics when it starts, not
        # when a graph poll (every 0.5 s) first shows it each topic's publisher.
        types = [*DEFAULT_TYPES, *RECORDED_TYPES]
        run.procs.append(start_process('selfstab_ros.ros.recorder', ns + parameter_rules(
            {'output': str(record), 'types': types}), logs / f'{tag}_recorder.log'))
        run.recorded = True


def start_bridge(run: Run, setting: GraphSetting, *, logs: Path) -> None:
    """Start the sim bridge of one run (once its supervisor is active)."""
    subscribers = 3 + (1 if run.recorded else 0)  # policy, supervisor, this demo (+ recorder)
    bridge = {**setting.bridge, 'wait_for_subscribers': subscribers}
    run.procs.append(start_process('sim_bridge.bridge_node',
                                   ['-r', f'__ns:=/{run.namespace}'] + parameter_rules(bridge),
                                   logs / f'{run.world}_{run.namespace}_bridge.log'))
    run.started = time.monotonic()
