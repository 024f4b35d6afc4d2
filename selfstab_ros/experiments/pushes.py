"""``selfstab experiment pushes``: pushes mid-recovery detected on the lander, and false alarms.

The nominal policy is Gymnasium LunarLander-v3's heuristic; the stabilizer runs ``lookahead``
on the shipped lander model under Z = |x| <= lambda, with a transition store recorded from the
heuristic (10% random actions, no gusts, seeds disjoint from the test seeds). Lateral gusts kick
vx as in the lander experiment. A gust applied during a recovery is detected when the next step
re-aims eta (or aborts the recovery as "jumped into Z"); a re-aim after a step without a gust is
a false alarm. Prints one table row per metric weighting.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Options:
    """The experiment's settings: episodes per row, recorded episodes, Z, nu, gusts."""

    episodes: int = 40
    record_episodes: int = 60
    lam: float = 0.2
    nu: int = 10
    jump_factor: float = StabilizerConfig().jump_factor
    gust_probability: float = 0.02


def run(options: Options, echo: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Run the experiment; ``echo`` gets the header and one markdown row per metric weighting.

    Returns the rows: ``detection``'s counts with the weighting under ``weights``.
    """
    from selfstab_ros.experiments.lander import metric_for, models_dir, safe_region
    from selfstab_ros.learning.lander_envs import Gust, heuristic_policy, make_env
    say = echo or (lambda line: None)
    env = make_env('gym')
    policy = heuristic_policy(env)
    base = SafetyModel.load(models_dir() / 'lander_gym_safety.npz')
    store = record_store(env, policy, range(10_000, 10_000 + options.record_episodes),
                         np.random.default_rng(0))
    gust = Gust(options.gust_probability, 0.2, 0.5)
    config = StabilizerConfig(strategy='lookahead', nudge_period=options.nu, exit_hysteresis=3,
                              jump_factor=options.jump_factor)
    say(f'recorded {len(store)} transitions; {options.episodes} episodes per row, gusts '
        f'p={options.gust_probability} |dvx| 0.2-0.5, lambda {options.lam}, nu {options.nu}')
    say('| metric | recoveries | gusts during recoveries | detected | false alarms | '
        'recovering steps |')
    say('|---|---|---|---|---|---|')
    rows = []
    for weights in ('x', 'all'):
        model = base.with_regions(safe=safe_region(options.lam, base.legitimate),
                                  metric=metric_for(weights, base))
        model.transitions = store
        r = detection(env, policy, model, gust, range(options.episodes), config)
        say(f"| {weights} | {r['recoveries']} | {r['gusts']} | {r['detected']} | "
            f"{r['false_alarms']} | {r['recovering_steps']} |")
        rows.append({'weights': weights, **r})
    return rows
