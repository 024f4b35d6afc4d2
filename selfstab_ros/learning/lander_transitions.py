"""``selfstab train lander-transitions``: give the shipped lander models recorded transitions.

The shipped ``config/models/lander_*_safety.npz`` carry Omega and Psi from training but no
transitions (s, a, s'), so the node's ``plan`` strategy could only fall back to ``lookahead``.
This command records epsilon-greedy episodes of the three nominal policies (the shipped DQN, its
early checkpoint, the heuristic) under the demo's shoves, leaves out every kicked step (a
kick is a change no action made; it ruins the local fits), keeps a bounded reservoir sample of
the rest, and writes the model back with its Omega, Psi, regions and metric unchanged.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.experiments.lander_eval import (
    POLICIES,
    SCENARIOS,
    load_policy,
    record_transitions,
)
from selfstab_ros.learning.lander_envs import ENV_KINDS, make_env
from selfstab_ros.resources import models_dir as shipped_models_dir

#: Recording seeds: the lander evaluation records from 530000 on and plays 30000..; these are
#: disjoint from both.
RECORD_SEED = 730_000


def add_transitions(model: SafetyModel, env_kind: str, *, episodes: int, capacity: int,
                    seed: int = RECORD_SEED) -> SafetyModel:
    """Return ``model`` with a store of ``capacity`` transitions recorded on ``env_kind``."""
    env = make_env(env_kind)
    policies = [load_policy(env, env_kind, name) for name in POLICIES]
    store = record_transitions(env, policies, SCENARIOS['shoves'], episodes=episodes,
                               seed=seed, capacity=capacity)
    model.transitions = store
    return model


@dataclass(frozen=True)
class Options:
    """Which models to give transitions: env kinds, episodes recorded, reservoir size, folder."""

    envs: tuple[str, ...] = ENV_KINDS
    episodes: int = 200
    capacity: int = 20_000
    models_dir: Path = field(default_factory=shipped_models_dir)


def run(options: Options, echo: Callable[[str], None] | None = None) -> list[Path]:
    """Record into each ``lander_<env>_safety.npz`` of ``models_dir`` and write it back.

    ``echo`` receives one line per model written; returns the paths written. Raises
    ``SelfStabError`` for an unknown env kind (before anything is written for it).
    """
    say = echo or (lambda line: None)
    written = []
    for env_kind in options.envs:
        if env_kind not in ENV_KINDS:
            raise SelfStabError(f'unknown env {env_kind!r}; choose from {list(ENV_KINDS)}')
        t0 = time.perf_counter()
        path = options.models_dir / f'lander_{env_kind}_safety.npz'
        model = add_transitions(SafetyModel.load(path), env_kind, episodes=options.episodes,
                                capacity=options.capacity)
        model.save(path)
        written.append(path)
        store = model.transitions
        say(f'{path}: {len(store)} transitions kept of {store.seen} recorded '
            f'({options.episodes} episodes, {time.perf_counter() - t0:.0f} s)')
    return written
