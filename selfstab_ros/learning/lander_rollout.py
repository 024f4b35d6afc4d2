"""One lander episode under a nominal policy, optionally supervised and perturbed.

The supervisor is the node's rule, the :class:`~selfstab_ros.supervisor.arbiter.Arbiter` in lock
step over the given :class:`Stabilizer`: the nominal action while Z holds, the stabilizing nudge,
between nudges the nominal (``between_nudges='nominal'``, the lander's configuration) or the
hold command, and the stop command (noop) when L fails or no nudge is found. Excursions out of
Z are the core's (:mod:`selfstab_ros.core.excursions`): one starts at a legitimate state outside
Z and ends recovered (Z again), left (L failed), superseded (a gust or shove produced the state)
or at the episode's end; its ``steps`` are the states spent outside Z.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.excursions import Excursion, ExcursionTracker
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.stabilizer import Mode, Stabilizer
from selfstab_ros.learning.lander_envs import Gust
from selfstab_ros.supervisor.arbiter import Arbiter, ArbiterConfig, Kind

FloatArray = NDArray[np.float64]
Policy = Callable[[FloatArray], int]

#: The lander's stop command (interfaces.md): noop.
STOP_ACTION = 0


def supervisor(stabilizer: Stabilizer, between_nudges: str = 'nominal') -> Arbiter:
    """The node's rule in lock step, with the lander's stop and hold command (noop)."""
    arbiter = Arbiter(ArbiterConfig(trigger='paired', between_nudges=between_nudges,
                                    stop_action=STOP_ACTION, hold_action=STOP_ACTION),
                      stabilizer)
    arbiter.set_active(True, 'active')
    return arbiter


@dataclass(frozen=True)
class EpisodeResult:
    """What one episode scored and how its excursions out of Z went.

    Attributes:
        seed: the environment seed.
        score: undiscounted return.
        steps: environment steps.
        outcome: ``landed`` (came to rest), ``crash`` (terminated otherwise) or ``timeout``.
        nudges: stabilizing nudges issued.
        stops: stop commands issued (L failed or no nudge found).
        gusts: gusts applied.
        excursions: times the state left Z.
        recovered: excursions that ended with Z holding again.
        recovery_steps: summed recovery time of the recovered excursions.
        kept: nudge steps where the strategy kept the nominal (minimal intervention).
        excursion_log: every excursion (the core's ExcursionTracker).
        states: every observed state, in the order the tracker saw them (an excursion's
            ``start`` indexes it), when the episode was played with ``keep_states``.

    """

    seed: int
    score: float
    steps: int
    outcome: str
    nudges: int = 0
    stops: int = 0
    gusts: int = 0
    excursions: int = 0
    recovered: int = 0
    recovery_steps: int = 0
    kept: int = 0
    excursion_log: tuple[Excursion, ...] = field(default=(), repr=False)
    states: FloatArray | None = field(default=None, repr=False)


def run_episode(env: object, policy: Policy, seed: int, *,
                stabilizer: Stabilizer | None = None, safety: SafetyModel | None = None,
                gust: Gust | None = None, gust_seed: int | None = None,
                between_nudges: str = 'nominal', arbiter: Arbiter | None = None,
                keep_states: bool = False) -> EpisodeResult:
    """Play one episode from ``env.reset(seed=seed)``.

    Args:
        env: a Gymnasium-API lander.
        policy: the nominal policy.
        seed: environment seed (same seeds across sweep cells make them comparable).
        stabilizer: the supervisor; None plays RL-only.
        safety: the model whose Z defines excursions (defaults to the stabilizer's); without
            either, no excursions are counted.
        gust: random perturbation; None for none.
        gust_seed: seed of the gust draws (defaults to ``seed``).
        between_nudges: what recovery steps between nudges play: the ``nominal`` action or
            the ``hold`` command (noop), as the node's parameter.
        arbiter: a configured arbiter to decide with instead (its stabilizer is used; e.g.
            built from the node's parameter file with ``selfstab_ros.supervisor.prepare``).
        keep_states: return every observed state (``EpisodeResult.states``).

    """
    if arbiter is None and stabilizer is not None:
        arbiter = supervisor(stabilizer, between_nudges)
    if arbiter is not None and arbiter.stabilizer is not None and stabilizer is None:
        stabilizer = arbiter.stabilizer
    model = safety if safety is not None else (stabilizer.model if stabilizer else None)
    rng = np.random.default_rng(seed if gust_seed is None else gust_seed)
    state, _ = env.reset(seed=seed)  # type: ignore[attr-defined]
    if arbiter is not None:
        arbiter.reset()
    score, steps = 0.0, 0
    nudges = stops = gusts = kept = 0
    tracker = (ExcursionTracker(model.is_safe, model.is_legitimate) if model is not None
               else None)
    kicked = False
    outcome = 'timeout'
    seen: list[FloatArray] = []
    while True:
        s = np.asarray(state, dtype=np.float64)
        if tracker is not None:
            tracker.observe(s, perturbed=kicked)
        if keep_states:
            seen.append(s)
        action = policy(s)
        if arbiter is not None:
            command = arbiter.step(s, action)
            if command.kind is Kind.ACTION:
                nudges += 1
            elif command.kind is Kind.STOP:
                stops += 1
            elif command.decision is not None and command.decision.mode is Mode.NOMINAL:
                kept += 1
            if command.kind is not Kind.NOMINAL:
                action = STOP_ACTION if command.action is None else command.action
        kicked = gust is not None and gust.maybe_apply(env, rng) != 0.0
        gusts += kicked
        state, reward, terminated, truncated, _ = env.step(action)  # type: ignore[attr-defined]
        score += float(reward)
        steps += 1
        if terminated or truncated:
            if terminated:
                outcome = 'landed' if float(reward) > 0 else 'crash'
            break
    log: tuple[Excursion, ...] = ()
    if keep_states:
        seen.append(np.asarray(state, dtype=np.float64))
    if tracker is not None:
        tracker.observe(np.asarray(state, dtype=np.float64), perturbed=kicked)
        tracker.finish()
        log = tuple(tracker.excursions)
    back = [e for e in log if e.recovered]
    return EpisodeResult(seed, score, steps, outcome, nudges, stops, gusts, len(log),
                         len(back), sum(e.steps for e in back), kept, log,
                         np.asarray(seen) if keep_states else None)


def evaluate(env: object, policy: Policy, seeds: list[int] | range) -> FloatArray:
    """Return the scores of RL-only episodes over ``seeds``."""
    return np.asarray([run_episode(env, policy, int(s)).score for s in seeds])
