"""A synthetic recorded run for tests and benchmarks: the paper's 20x20 grid, supervised.

``write_grid_run`` simulates a grid robot (cells (1,1)-(20,20), safe square (6,6)-(15,15),
actions N S E W), a wandering nominal policy, random pushes out of the safe square, and a
supervisor (the node's :class:`~selfstab_ros.supervisor.arbiter.Arbiter`, paired trigger, over
``grid_model``) choosing each ``cmd``; it writes the topics
of docs/interfaces.md (state, nominal_cmd, cmd, supervisor_events, perturbations, episodes, and
the supervisor's ``~/config`` saying what it runs: the node's defaults with trigger ``paired``
and strategy ``greedy``) to an MCAP file with our writer, serialized by rclpy exactly as the
nodes publish them. Seeded.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from selfstab_ros.core import SafetyModel, Stabilizer, StabilizerConfig
from selfstab_ros.recording.writer import McapWriter, WriterConfig
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Kind
from selfstab_ros.supervisor.config import TOPICS, config_document
from selfstab_ros.supervisor.params import PARAMETERS
from selfstab_ros.worlds.maze import MOVES, maze_safety_model

STOP = -1
#: the simulated supervisor's parameters that are not the node's defaults
SIMULATED = {'trigger': 'paired', 'strategy': 'greedy'}


def build_grid_model() -> SafetyModel:
    """Return a grid SafetyModel whose Omega saw every move from every cell, Psi every cell."""
    model = maze_safety_model()
    for r in range(1, 21):
        for c in range(1, 21):
            for a, (dr, dc) in enumerate(MOVES):
                nxt = (min(max(r + dr, 1), 20), min(max(c + dc, 1), 20))
                model.observe((r, c), a, nxt)
    return model


def grid_model(path: str | os.PathLike[str]) -> Path:
    """Write ``build_grid_model()`` to ``path`` (.npz) and return the path."""
    return build_grid_model().save(path)


@dataclass(frozen=True)
class GridRun:
    """What ``write_grid_run`` wrote: the file and the supervisor's ground truth."""

    path: Path
    steps: int
    overrides: int  # steps whose cmd differs from the nominal
    overridden: int  # steps whose cmd is not the nominal passed through (a nudge may equal it)
    recoveries_started: int
    recoveries_ended: int
    perturbations: int


def _step(state: tuple[int, int], action: int) -> tuple[int, int]:
    if action == STOP:
        return state
    dr, dc = MOVES[action]
    return (min(max(state[0] + dr, 1), 20), min(max(state[1] + dc, 1), 20))


def write_grid_run(path: str | os.PathLike[str], *, seconds: float = 60.0, rate: float = 50.0,
                   seed: int = 0, perturb_probability: float = 0.03, episode_steps: int = 250,
                   start_ns: int = 1_700_000_000_000_000_000,
                   config: WriterConfig | None = None) -> Path:
    """Simulate and record a supervised grid run; return the path (see :func:`run_truth`)."""
    return _simulate(Path(path), seconds, rate, seed, perturb_probability, episode_steps,
                     start_ns, config).path


def run_truth(path: str | os.PathLike[str], **kwargs: float | int) -> GridRun:
    """Like :func:`write_grid_run`, returning the ground truth with the path."""
    return _simulate(Path(path), float(kwargs.get('seconds', 60.0)),
                     float(kwargs.get('rate', 50.0)), int(kwargs.get('seed', 0)),
                     float(kwargs.get('perturb_probability', 0.03)),
                     int(kwargs.get('episode_steps', 250)),
                     int(kwargs.get('start_ns', 1_700_000_000_000_000_000)), None)


def _simulate(path: Path, seconds: float, rate: float, seed: int, p_push: float,
              episode_steps: int, start_ns: int, config: WriterConfig | None) -> GridRun:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, Int32, String

    rng = np.random.default_rng(seed)
    stab = Stabilizer(build_grid_model(), StabilizerConfig(strategy='greedy'))
    # The node's rule, paired trigger (one cmd per state + nominal); like the node, it knows
    # nothing of episodes.
    arbiter = Arbiter(ArbiterConfig(trigger='paired'), stab)
    arbiter.set_active(True, 'active')
    w = McapWriter(path, config or WriterConfig(flush_interval=0.0))
    t_state = w.add_topic('/state', 'std_msgs/msg/Float64MultiArray')
    t_nom = w.add_topic('/nominal_cmd', 'std_msgs/msg/Int32')
    t_cmd = w.add_topic('/cmd', 'std_msgs/msg/Int32')
    t_ev = w.add_topic('/supervisor_events', 'std_msgs/msg/String')
    t_pert = w.add_topic('/perturbations', 'std_msgs/msg/String')
    t_epi = w.add_topic('/episodes', 'std_msgs/msg/String')
    t_config = w.add_topic('/supervisor/config', 'std_msgs/msg/String')
    seq = {'ev': 0, 'pert': 0, 'epi': 0}

    def emit_json(tid: int, key: str, t: int, body: dict[str, object]) -> None:
        body = {'seq': seq[key], 'stamp': t / 1e9, **body}
        seq[key] += 1
        w.write(tid, serialize_message(String(data=json.dumps(body))), t, t)

    w.write(t_config, serialize_message(String(data=config_document(
        seq=0, stamp=start_ns / 1e9 - 1.0, why='activated', node='/supervisor',
        parameters={**{p.name: p.default for p in PARAMETERS}, **SIMULATED}, model=None,
        topics={t: f'/{t}' for t in TOPICS}, learning={'learning': False, 'learned': 0}))),
        start_ns - 1_000_000_000, start_ns - 1_000_000_000)
    period = int(1e9 / rate)
    n = int(seconds * rate)
    state = (int(rng.integers(6, 16)), int(rng.integers(6, 16)))
    episode, overrides, overridden, pushes = 0, 0, 0, 0
    for k in range(n):
        t = start_ns + k * period
        if k and k % episode_steps == 0:
            emit_json(t_epi, 'epi', t - 1000, {'episode': episode, 'score': 0, 'outcome':
                                               'timeout', 'steps': episode_steps})
            episode += 1
            state = (int(rng.integers(6, 16)), int(rng.integers(6, 16)))
        if rng.random() < p_push:
            before = state
            extent = int(rng.integers(1, 6))
            dr, dc = MOVES[int(rng.integers(0, 4))]
            state = (min(max(state[0] + dr * extent, 1), 20),
                     min(max(state[1] + dc * extent, 1), 20))
            pushes += 1
            emit_json(t_pert, 'pert', t - 500, {'episode': episode, 'step': k,
                                                'before': list(before), 'after': list(state),
                                                'extent': extent, 'legitimate': True})
        s = Float64MultiArray()
        s.data = [float(state[0]), float(state[1])]
        w.write(t_state, serialize_message(s), t, t)
        nominal = int(rng.integers(0, 4))
        w.write(t_nom, serialize_message(Int32(data=nominal)), t + 1_000_000, t + 1_000_000)
        arbiter.on_state(t, np.array(state, dtype=np.float64))
        command = arbiter.on_nominal(t + 1_000_000, nominal, payload=nominal)
        if command is None:  # cannot happen: the pair is complete
            raise RuntimeError('the paired arbiter gave no command for a state + nominal')
        if command.kind is Kind.NOMINAL:
            cmd = nominal
        elif command.kind is Kind.ACTION and command.action is not None:
            cmd = int(command.action)
        else:
            cmd = STOP
        overrides += cmd != nominal
        overridden += command.kind is not Kind.NOMINAL
        for ev in command.events:
            if ev.kind in ('started', 'ended', 'aborted'):
                emit_json(t_ev, 'ev', t + 1_500_000, ev.to_dict())
        w.write(t_cmd, serialize_message(Int32(data=cmd)), t + 2_000_000, t + 2_000_000)
        state = _step(state, cmd)
    w.close()
    return GridRun(path, n, overrides, overridden, stab.recoveries_started,
                   stab.recoveries_ended, pushes)
