"""``selfstab experiment pushes``: pushes mid-recovery detected on the lander, and false alarms.

The nominal policy is Gymnasium LunarLander-v3's heuristic; the stabilizer runs ``lookahead``
on the shipped lander model under Z = |x| <= lambda, with a transition store recorded from the
heuristic (10% random actions, no gusts, seeds disjoint from the test seeds). Lateral gusts kick
vx as in the lander experiment. A gust applied during a recovery is detected when the next step
re-aims eta (or aborts the recovery as "jumped into Z"); a re-aim after a step without a gust is
a false alarm. Prints one table row per metric weighting.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from selfstab_ros.core import Mode, SafetyModel, Stabilizer, StabilizerConfig
from selfstab_ros.core.transitions import TransitionStore


def record_store(env: Any, policy: Callable[[Any], int], seeds: Sequence[int],
                 rng: np.random.Generator, explore: float = 0.1) -> TransitionStore:
    """Record the policy's transitions (with ``explore`` random actions) into a store."""
    store = TransitionStore(8, 4, capacity=100_000, seed=0)
    for seed in seeds:
        s, _ = env.reset(seed=seed)
        while True:
            a = policy(np.asarray(s)) if rng.random() > explore else int(rng.integers(4))
            s2, _, term, trunc, _ = env.step(a)
            store.add(s, a, s2)
            s = s2
            if term or trunc:
                break
    return store


def detection(env: Any, policy: Callable[[Any], int], model: SafetyModel, gust: Any,
              seeds: Sequence[int], config: StabilizerConfig) -> dict[str, int]:
    """Count gusts during recoveries, those detected, and false alarms, over ``seeds``."""
    out = dict(gusts=0, detected=0, false_alarms=0, recovering_steps=0, recoveries=0)
    for seed in seeds:
        stabilizer = Stabilizer(model, config)
        rng = np.random.default_rng(seed + 7919)
        s, _ = env.reset(seed=seed)
        kicked = False
        while True:
            s = np.asarray(s, dtype=np.float64)
            was, before = stabilizer.recovering, stabilizer.retargets
            decision = stabilizer.step(s)
            jumped_in = any('jumped' in e.reason for e in decision.events)
            hit = stabilizer.retargets > before or jumped_in
            if was:
                out['recovering_steps'] += 1
                if kicked:
                    out['gusts'] += 1
                    out['detected'] += int(hit)
                elif hit:
                    out['false_alarms'] += 1
            action = policy(s)
            if decision.mode is Mode.NUDGE and decision.action is not None:
                action = decision.action
            kicked = gust.maybe_apply(env, rng) != 0.0
            s, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        out['recoveries'] += stabilizer.recoveries_started
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment; print one markdown row per metric weighting."""
    parser = argparse.ArgumentParser(prog='selfstab experiment pushes', description=__doc__)
    parser.add_argument('--episodes', type=int, default=40)
    parser.add_argument('--record-episodes', type=int, default=60)
    parser.add_argument('--lam', type=float, default=0.2, help='lambda of Z: |x| <= lambda')
    parser.add_argument('--nu', type=int, default=10, help='nudge period')
    parser.add_argument('--jump-factor', type=float, default=StabilizerConfig().jump_factor)
    parser.add_argument('--gust-probability', type=float, default=0.02)
    args = parser.parse_args(argv)
    from selfstab_ros.experiments.lander import MODELS_DIR, metric_for, safe_region
    from selfstab_ros.learning.lander_envs import Gust, heuristic_policy, make_env
    env = make_env('gym')
    policy = heuristic_policy(env)
    base = SafetyModel.load(MODELS_DIR / 'lander_gym_safety.npz')
    store = record_store(env, policy, range(10_000, 10_000 + args.record_episodes),
                         np.random.default_rng(0))
    gust = Gust(args.gust_probability, 0.2, 0.5)
    config = StabilizerConfig(strategy='lookahead', nudge_period=args.nu, exit_hysteresis=3,
                              jump_factor=args.jump_factor)
    print(f'recorded {len(store)} transitions; {args.episodes} episodes per row, gusts '
          f'p={args.gust_probability} |dvx| 0.2-0.5, lambda {args.lam}, nu {args.nu}')
    print('| metric | recoveries | gusts during recoveries | detected | false alarms | '
          'recovering steps |')
    print('|---|---|---|---|---|---|')
    for weights in ('x', 'all'):
        model = base.with_regions(safe=safe_region(args.lam, base.legitimate),
                                  metric=metric_for(weights, base))
        model.transitions = store
        r = detection(env, policy, model, gust, range(args.episodes), config)
        print(f"| {weights} | {r['recoveries']} | {r['gusts']} | {r['detected']} | "
              f"{r['false_alarms']} | {r['recovering_steps']} |", flush=True)
    return 0
