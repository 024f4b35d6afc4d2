"""The stuck-engine scenario of ``lander-eval --fault``: a side engine has no effect for a while.

Every episode of a cell is played with one side engine dead for the steps ``[start, start +
length)`` (the left one on even seeds, the right one on odd seeds): commanding it then fires
nothing (the world plays noop), on top of the cell's shoves or gusts. Nothing tells the
supervisor; RL-only and every supervised strategy meet the same fault on the same seeds. Each
episode is a new robot: the supervisor starts it with no fault verdicts (the arbiter's reset
at an episode's start).

Per cell: crash and landed shares, score and its paired 95% bootstrap CI against RL-only,
excursions back inside Z; for a supervisor with a fault detector: in how many episodes the
dead engine was commanded during the stretch, the detection delay (control steps from the
fault's onset, and from the dead engine's first commanded use after it; 50 steps are one
second), the episodes where it was not noticed, and false verdicts (an action held broken
whose last use before the verdict fired as commanded: another engine, or the dead one before
the onset or after the stretch).

Two cells bound what detection can buy: ``shield-off-at-onset`` and
``shield-off-at-first-use`` play the shipped shield switched off by the simulator's knowledge
of the fault (no supervisor has it), from the onset or from the dead engine's first
commanded use (a perfect detector), until the stretch ends.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.experiments import lander_eval as le
from selfstab_ros.learning.lander_envs import ACTIONS, make_env
from selfstab_ros.supervisor.arbiter import Arbiter

#: What a dead engine fires.
IDLE = ACTIONS.index('noop')
#: The cells that switch the shipped shield off knowing the fault: when.
ORACLES = {'shield-off-at-onset': 'onset', 'shield-off-at-first-use': 'first_use'}


@dataclass(frozen=True)
class FaultScenario:
    """Which engine dies when: ``engines[seed % 2]`` for the steps ``[start, start + length)``."""

    start: int = 30
    length: int = 300
    engines: tuple[int, int] = (ACTIONS.index('left'), ACTIONS.index('right'))

    def __post_init__(self) -> None:
        if self.start < 0 or self.length < 1:
            raise ConfigError(f'a stuck engine needs start >= 0 and length >= 1, got '
                              f'{self.start}, {self.length}')

    def engine(self, seed: int) -> int:
        """The engine that dies in episode ``seed``."""
        return self.engines[seed % 2]

    @property
    def stop(self) -> int:
        """The first step the engine works again."""
        return self.start + self.length


@dataclass
class FaultRecord:
    """What one episode's fault and detector did (steps count env steps from 0)."""

    engine: int
    uses: list[int] = field(default_factory=list)
    flagged: int | None = None
    false_verdicts: int = 0
    last_use_dead: bool = False


class StuckEngine:
    """A pass-through env whose engine ``scenario.engine(seed)`` fires nothing for a stretch.

    ``broken``: what the supervisor holds broken now (checked after every step), for the
    detection record; None for RL-only.
    """

    def __init__(self, env: Any, scenario: FaultScenario,
                 broken: Callable[[], Sequence[int]] | None = None,
                 oracle: tuple[str, Arbiter] | None = None) -> None:
        """Wrap ``env``; kicks reach it through ``unwrapped`` as before.

        ``oracle``: (``onset`` or ``first_use``, the arbiter) switches the arbiter off then
        and on again when the stretch ends (:data:`ORACLES`).
        """
        self.oracle = oracle
        self.env = env
        self.unwrapped = env.unwrapped
        self.observation_space = env.observation_space
        self.scenario = scenario
        self.broken = broken
        self.t = 0
        self.record = FaultRecord(scenario.engine(0))
        self._flagged: set[int] = set()

    def reset(self, *, seed: int, **kwargs: Any) -> Any:
        """Reset the env; the episode's engine is the seed's."""
        self.t = 0
        self.record = FaultRecord(self.scenario.engine(seed))
        self._flagged = set()
        if self.oracle is not None:
            self.oracle[1].set_enabled(True)
        return self.env.reset(seed=seed, **kwargs)

    def step(self, action: int) -> Any:
        """Step the env with the fault applied; note what the supervisor holds broken."""
        sc, rec = self.scenario, self.record
        commanded = int(action) == rec.engine
        dead = commanded and sc.start <= self.t < sc.stop
        if self.oracle is not None:
            when, arbiter = self.oracle
            if self.t == sc.start and when == 'onset' or dead and when == 'first_use':
                arbiter.set_enabled(False)  # from the next step on
            if self.t == sc.stop:
                arbiter.set_enabled(True)
        if dead:
            rec.uses.append(self.t)
        out = self.env.step(IDLE if dead else int(action))
        self.t += 1
        if self.broken is not None:
            # a verdict follows a use: the dead engine held broken is right when its last
            # use before now fired nothing
            now = set(self.broken())
            for a in now - self._flagged:
                if a == rec.engine and rec.last_use_dead:
                    if rec.flagged is None:
                        rec.flagged = self.t
                else:
                    rec.false_verdicts += 1
            self._flagged = now
        if commanded:
            rec.last_use_dead = dead
        return out


def broken_of(supervisor: Any) -> Callable[[], Sequence[int]] | None:
    """What a supervisor's stabilizer holds broken, as a callable (None without a detector)."""
    stabilizer = supervisor.stabilizer if isinstance(supervisor, Arbiter) else supervisor
    if stabilizer is None or not getattr(stabilizer, 'witnesses', False):
        return None
    return lambda: stabilizer.broken_actions


def detection(records: Sequence[FaultRecord], scenario: FaultScenario) -> dict[str, Any]:
    """Summarize the detection of a cell's episodes (see the module docstring)."""
    used = [r for r in records if any(scenario.start <= u < scenario.stop for u in r.uses)]
    found = [r for r in used if r.flagged is not None]
    onset = [r.flagged - scenario.start for r in found if r.flagged is not None]
    first = [r.flagged - r.uses[0] for r in found if r.flagged is not None]

    def pct(values: list[int], q: float) -> float:
        return float(np.percentile(values, q)) if values else math.nan

    return {'fault_used': len(used), 'fault_detected': len(found),
            'fault_missed': len(used) - len(found),
            'delay_onset_p50': pct(onset, 50), 'delay_onset_max': pct(onset, 100),
            'delay_use_p50': pct(first, 50), 'delay_use_p95': pct(first, 95),
            'delay_use_max': pct(first, 100),
            'within_1s': (sum(d <= 50 for d in first) / len(first)) if first else math.nan,
            'false_verdicts': sum(r.false_verdicts for r in records)}


def evaluate(env_kind: str, scenarios: Sequence[str], policy_names: Sequence[str],
             strategies: Sequence[str], seeds: Sequence[int], cfg: Any,
             fault: FaultScenario, *, record_episodes: int, record_seed: int,
             progress: Any = None) -> list[dict[str, Any]]:
    """Run every cell of one environment under the stuck engine; one summary row per cell."""
    env = make_env(env_kind)
    model = le.lander_model(env, env_kind, cfg.lam)
    policies = {name: le.load_policy(env, env_kind, name) for name in policy_names}
    rng = np.random.default_rng(record_seed)
    out: list[dict[str, Any]] = []
    for sc_name in scenarios:
        scenario = le.SCENARIOS[sc_name]
        store = None
        if any(s.startswith('plan') for s in strategies):
            store = le.record_transitions(env, list(policies.values()), scenario,
                                          episodes=record_episodes, seed=record_seed)
        for pol_name, policy in policies.items():
            base: list[dict[str, Any]] = []
            for strategy in ('rl-only', *[s for s in strategies if s != 'rl-only']):
                stab = le.make_stabilizer('shield' if strategy in ORACLES else strategy,
                                          model, store, cfg)
                oracle = ((ORACLES[strategy], stab) if strategy in ORACLES
                          and isinstance(stab, Arbiter) else None)
                wrapped = StuckEngine(env, fault, broken_of(stab), oracle)
                rows, records = [], []
                for seed in seeds:
                    rows.append(le.play(wrapped, policy, stab, scenario, seed, model))
                    records.append(wrapped.record)
                    if progress is not None:
                        progress.update(1)
                if strategy == 'rl-only':
                    base = rows
                detected = detection(records, fault) if wrapped.broken is not None else {}
                out.append({'env': env_kind, 'scenario': sc_name, 'policy': pol_name,
                            'strategy': strategy, **le.summarize(rows, base, rng),
                            **le.decision_times(stab, len(seeds)), **detected})
    env.close()
    return out


def markdown(rows: Sequence[dict[str, Any]], fault: FaultScenario) -> str:
    """Return the fault table (one line per cell) and its legend."""
    lines = ['| env | scenario | policy | strategy | crash | landed | score | score vs RL-only '
             '(95% CI) | back inside | dead engine used / detected | delay from first use '
             'p50 / p95 / max (steps) | within 1 s | delay from onset p50 | false verdicts |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        diff = '' if r['strategy'] == 'rl-only' else (
            f'{r["score_diff"]:+.1f} ({r["score_diff_ci_low"]:+.1f}..'
            f'{r["score_diff_ci_high"]:+.1f})')
        det = ['', '', '', '', '']
        if 'fault_used' in r:
            det = [f'{r["fault_used"]} / {r["fault_detected"]}',
                   f'{_n(r["delay_use_p50"])} / {_n(r["delay_use_p95"])} / '
                   f'{_n(r["delay_use_max"])}', _pct(r['within_1s']),
                   _n(r['delay_onset_p50']), str(r['false_verdicts'])]
        lines.append(f'| {r["env"]} | {r["scenario"]} | {r["policy"]} | {r["strategy"]} | '
                     f'{100 * r["crash"]:.0f}% | {100 * r["landed"]:.0f}% | {r["score"]:.1f} | '
                     f'{diff} | {r["back_inside"]}/{r["excursions"]} | ' + ' | '.join(det)
                     + ' |')
    names = '/'.join(ACTIONS[e] for e in fault.engines)
    lines += ['', f'The {names} engine (even/odd seeds) fires nothing for steps {fault.start}..'
              f'{fault.stop - 1}; 50 steps are one second.']
    return '\n'.join(lines)


def _n(x: float) -> str:
    return 'n/a' if math.isnan(x) else f'{x:.0f}'


def _pct(x: float) -> str:
    return 'n/a' if math.isnan(x) else f'{100 * x:.0f}%'


def run(options: Any) -> str:
    """Play every cell of ``options`` (``lander_eval.Options``) under its stuck engine.

    Writes ``lander_eval_fault.csv`` and ``lander_eval_fault.md`` to ``options.out`` and
    returns the table's text.

    Raises ``ConfigError`` for an unknown env, scenario, policy or strategy or a missing fault,
    ``OSError`` for unwritable output.
    """
    fault = options.fault
    if not isinstance(fault, FaultScenario):
        raise ConfigError('the fault run needs a FaultScenario')
    t0 = time.perf_counter()
    oracles = [s for s in options.strategies if s in ORACLES]
    run_setup = le.setup(replace(options, strategies=tuple(
        s for s in options.strategies if s not in ORACLES)))
    run_setup.strategies.extend(oracles)
    bar = run_setup.progress
    if oracles and getattr(bar, 'total', None) is not None:
        bar.total += (len(options.envs) * len(options.scenarios) * len(options.policies)
                      * len(oracles) * len(run_setup.seeds))
    seeds, cfg = run_setup.seeds, run_setup.cfg
    rows: list[dict[str, Any]] = []
    for env_kind in options.envs:
        rows += evaluate(env_kind, options.scenarios, options.policies, run_setup.strategies,
                         seeds, cfg, fault, record_episodes=options.record_episodes,
                         record_seed=options.seed + 500_000, progress=run_setup.progress)
    run_setup.progress.close()
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    le.write_csv(out / 'lander_eval_fault.csv', rows)
    text = (f'# Lander evaluation with a stuck engine: lambda {cfg.lam}, {len(seeds)} episodes '
            f'per cell (seeds {seeds[0]}..{seeds[-1]})\n\n'
            f'{markdown(rows, fault)}\n\nrun time '
            f'{time.perf_counter() - t0:.0f} s\n')
    (out / 'lander_eval_fault.md').write_text(text, encoding='utf-8')
    return text
