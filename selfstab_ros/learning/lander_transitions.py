"""``selfstab train lander-transitions``: give the shipped lander models recorded transitions.

The shipped ``config/models/lander_*_safety.npz`` carry Omega and Psi from training but no
transitions (s, a, s'), so the node's ``plan`` strategy could only fall back to ``lookahead``.
This command records epsilon-greedy episodes of the three nominal policies (the shipped DQN, its
early checkpoint, the heuristic) under the demo's shoves, leaves out every kicked step (a
kick is a change no action made; it ruins the local fits), keeps a bounded reservoir sample of
the rest, and writes the model back with its Omega, Psi, regions and metric unchanged.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.experiments.lander_eval import (
    MODELS_DIR,
    POLICIES,
    SCENARIOS,
    load_policy,
    record_transitions,
)
from selfstab_ros.learning.lander_envs import ENV_KINDS, make_env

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


def main(argv: Sequence[str] | None = None) -> int:
    """Record and write the models; return the exit code."""
    p = argparse.ArgumentParser(prog='selfstab train lander-transitions',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--envs', default=','.join(ENV_KINDS))
    p.add_argument('--episodes', type=int, default=200)
    p.add_argument('--capacity', type=int, default=20_000,
                   help='transitions kept per model (a seeded reservoir sample)')
    p.add_argument('--models-dir', type=Path, default=MODELS_DIR,
                   help='where lander_<env>_safety.npz are read and written')
    args = p.parse_args(list(argv) if argv is not None else None)
    try:
        for env_kind in args.envs.split(','):
            if env_kind not in ENV_KINDS:
                raise SelfStabError(f'unknown env {env_kind!r}; choose from {list(ENV_KINDS)}')
            t0 = time.perf_counter()
            path = args.models_dir / f'lander_{env_kind}_safety.npz'
            model = add_transitions(SafetyModel.load(path), env_kind, episodes=args.episodes,
                                    capacity=args.capacity)
            model.save(path)
            store = model.transitions
            print(f'{path}: {len(store)} transitions kept of {store.seen} recorded '
                  f'({args.episodes} episodes, {time.perf_counter() - t0:.0f} s)')
    except (SelfStabError, OSError) as exc:
        print(f'selfstab train lander-transitions: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
