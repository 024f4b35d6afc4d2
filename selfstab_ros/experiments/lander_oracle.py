"""``selfstab experiment lander-oracle``: could *any* controller have brought the excursion back.

For the cells of ``lander-eval`` (env x scenario x policy), each strategy's episodes are played
exactly as there (same seeds, kicks, stores), with every applied action recorded. A judged
excursion the strategy brought back inside Z is recoverable (the strategy proved it). For each
one it did not bring back, an **oracle** searches the true simulator from the excursion's first
state for an action sequence that reaches Z (|x| <= lambda, in L) before the episode ends
(crash, landing, leaving L, the 1000-step limit):

* the state is reached again by **replaying** the episode from ``reset(seed)`` with the recorded
  actions and the same kick schedule (both landers are deterministic given seed, actions and
  kicks; the replayed state is checked against the recorded one), so no simulator needs a
  save/restore API and nothing here imports ``sim_bridge``;
* candidates (``OracleBudget.rollouts`` of them, each at most ``horizon`` steps) are first the
  **seeds**: the closed-loop nominal policies (the heuristic flies to x = 0), each side engine
  held for a few blocks and then the heuristic, and the strategy's own actions; then a
  **cross-entropy search** over open-loop sequences of actions held ``hold`` steps, its
  per-block action distribution refitted to the ``elite`` candidates that came closest to Z;
* the kicks keep coming as scheduled during a candidate (the world as it was); a found
  recovery with a kick on the way is counted in ``found_kicked``.

A found sequence proves recoverability in the true simulator; "not found" is only "not found
within the budget", so the oracle's share is a **lower bound** on what is recoverable. Per
(cell, strategy): judged excursions, the strategy's back inside, the oracle-recoverable ones
(back inside + found), the strategy's share *of the recoverable*, and how the unrecoverable
ones ended.

Outputs in ``--out`` (default ``out/lander_oracle``): ``lander_oracle.csv`` (one row per cell
and strategy), ``lander_oracle_excursions.csv`` (one row per searched excursion),
``lander_oracle.md`` (the printed table) and ``lander_oracle.png``.
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.experiments import lander_eval as le
from selfstab_ros.learning.lander_envs import ACTIONS, ENV_KINDS, heuristic_policy, make_env

FloatArray = NDArray[np.float64]
Policy = Callable[[FloatArray], int]
#: A candidate controller: (steps since the excursion's start, state) -> action.
Controller = Callable[[int, FloatArray], int]


@dataclass(frozen=True)
class OracleBudget:
    """How hard the oracle searches per excursion.

    Attributes:
        rollouts: the most candidates tried (seeds included).
        horizon: the most steps a candidate plays after the excursion's start.
        hold: steps an open-loop action is held (the search's block).
        population: candidates per cross-entropy iteration.
        elite: the closest candidates the next iteration's distribution is fitted to.
        smoothing: weight of the uniform distribution mixed into each refit.
        seed: the search's random generator.

    """

    rollouts: int = 64
    horizon: int = 250
    hold: int = 5
    population: int = 16
    elite: int = 4
    smoothing: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.rollouts < 1 or self.horizon < 1 or self.hold < 1:
            raise ConfigError(f'oracle budget needs rollouts, horizon, hold >= 1: {self}')
        if not 1 <= self.elite <= self.population:
            raise ConfigError(f'oracle budget needs 1 <= elite <= population: {self}')
        if not 0.0 <= self.smoothing <= 1.0:
            raise ConfigError(f'oracle smoothing must be in [0, 1], got {self.smoothing}')


#: ``--quick``: a few candidates over a short horizon (tests, smoke runs).
QUICK_BUDGET = OracleBudget(rollouts=8, horizon=120, population=4, elite=2)


class ActionLog:
    """A pass-through env that records the applied actions and the observed states.

    ``run_episode`` (via ``lander_eval.play``) plays on it as on the env; kicks reach the
    lander through ``unwrapped`` as before.
    """

    def __init__(self, env: Any) -> None:
        """Wrap ``env``."""
        self.env = env
        self.unwrapped = env.unwrapped
        self.observation_space = env.observation_space
        self.actions: list[int] = []
        self.states: list[FloatArray] = []

    def reset(self, **kwargs: Any) -> Any:
        """Reset the env and the log."""
        obs, info = self.env.reset(**kwargs)
        self.actions, self.states = [], [np.asarray(obs, dtype=np.float64)]
        return obs, info

    def step(self, action: int) -> Any:
        """Step the env; log the action and the state it led to."""
        out = self.env.step(action)
        self.actions.append(int(action))
        self.states.append(np.asarray(out[0], dtype=np.float64))
        return out


@dataclass(frozen=True)
class Attempt:
    """One candidate's rollout from an excursion's start.

    Attributes:
        found: Z held (in L) at some state before the episode ended.
        steps: steps played (to Z when found).
        closest: the smallest |x| - lambda reached (<= 0 when found).
        ended: ``recovered``, ``left``, ``crash``, ``landed``, ``timeout`` or ``horizon``.
        kicked: a kick came between the start and the end of the rollout.
        actions: the actions played.

    """

    found: bool
    steps: int
    closest: float
    ended: str
    kicked: bool
    actions: tuple[int, ...]


def attempt(env: Any, model: SafetyModel, scenario: le.Scenario, seed: int,
            prefix: Sequence[int], controller: Controller, horizon: int, lam: float,
            expect: FloatArray | None = None) -> Attempt:
    """Replay ``prefix`` from ``reset(seed)`` with the episode's kicks, then play ``controller``.

    Raises:
        RuntimeError: the replayed state differs from ``expect`` (the env is not deterministic).

    """
    kicks = le.episode_kicks(scenario, seed)  # the schedule lander_eval.play uses
    obs, _ = env.reset(seed=seed)
    for a in prefix:
        kicks.maybe_apply(env)
        obs, *_ = env.step(a)
    s = np.asarray(obs, dtype=np.float64)
    if expect is not None and not np.array_equal(s, expect):
        raise RuntimeError(f'replay of seed {seed} to step {len(prefix)} reached {s}, '
                           f'recorded {expect}: the env is not deterministic')
    closest, kicked, played = abs(s[0]) - lam, False, []
    ended = 'horizon'
    for k in range(horizon):
        a = int(controller(k, s))
        kicked |= kicks.maybe_apply(env) != 0.0
        obs, reward, terminated, truncated, _ = env.step(a)
        played.append(a)
        s = np.asarray(obs, dtype=np.float64)
        closest = min(closest, abs(s[0]) - lam)
        if not model.is_legitimate(s):
            ended = 'left'
            break
        if model.is_safe(s):
            return Attempt(True, k + 1, closest, 'recovered', kicked, tuple(played))
        if terminated or truncated:
            ended = ('timeout' if not terminated else
                     'landed' if float(reward) > 0 else 'crash')
            break
    return Attempt(False, len(played), closest, ended, kicked, tuple(played))


def open_loop(actions: Sequence[int]) -> Controller:
    """A controller that plays ``actions`` in order, then noop."""
    seq = list(actions)
    return lambda k, s: seq[k] if k < len(seq) else 0


def then_policy(actions: Sequence[int], policy: Policy) -> Controller:
    """A controller that plays ``actions``, then the closed-loop ``policy``."""
    seq = list(actions)
    return lambda k, s: seq[k] if k < len(seq) else int(policy(s))


def seeds(policies: dict[str, Policy], own: Sequence[int], hold: int
          ) -> list[tuple[str, Controller]]:
    """The first candidates: closed-loop policies, side engine then heuristic, the strategy's own.

    ``policies`` must hold ``heuristic``. Actions: 1 left engine (pushes right), 3 right.
    """
    heur = policies['heuristic']
    out: list[tuple[str, Controller]] = [
        (f'policy:{name}', (lambda p: (lambda k, s: int(p(s))))(pol))
        for name, pol in policies.items()]
    for blocks in (2, 4, 8):
        for a in (1, 3, 2):
            out.append((f'{ACTIONS[a]}x{blocks * hold}+heuristic',
                        then_policy([a] * (blocks * hold), heur)))
    out.append(('own', open_loop(own)))
    out.append(('own+heuristic', then_policy(list(own)[:hold * 4], heur)))
    return out


@dataclass(frozen=True)
class Verdict:
    """The oracle's answer for one excursion.

    Attributes:
        found: a recovering sequence was found.
        by: the candidate that found it (a seed's name or ``cem``), or ``''``.
        rollouts: candidates tried.
        closest: the smallest |x| - lambda any candidate reached.
        steps: the found sequence's steps to Z (0 when not found).
        kicked: a kick came on the found sequence's way.
        actions: the found sequence (played from the excursion's start): the proof.

    """

    found: bool
    by: str
    rollouts: int
    closest: float
    steps: int = 0
    kicked: bool = False
    actions: tuple[int, ...] = ()


def search(env: Any, model: SafetyModel, scenario: le.Scenario, seed: int,
           actions: Sequence[int], states: Sequence[FloatArray], start: int,
           policies: dict[str, Policy], budget: OracleBudget, lam: float) -> Verdict:
    """Search for a sequence that brings the excursion starting at observed state ``start`` back.

    ``actions``/``states``: the episode's applied actions and observed states (``states[t]``
    before ``actions[t]``). Seeds first, then cross-entropy over held open-loop actions.
    """
    if start >= len(actions):  # the excursion began at the episode's last state
        return Verdict(False, '', 0, abs(float(states[start][0])) - lam)
    prefix = list(actions[:start])
    remaining = 1000 - start
    horizon = min(budget.horizon, remaining)
    rng = np.random.default_rng(budget.seed + seed * 7 + start)
    tried: list[Attempt] = []
    best = math.inf

    def run(name: str, ctrl: Controller) -> Verdict | None:
        nonlocal best
        check = states[start] if not tried else None
        a = attempt(env, model, scenario, seed, prefix, ctrl, horizon, lam, expect=check)
        tried.append(a)
        best = min(best, a.closest)
        if a.found:
            return Verdict(True, name, len(tried), a.closest, a.steps, a.kicked, a.actions)
        return None

    for name, ctrl in seeds(policies, actions[start:start + horizon], budget.hold):
        if len(tried) >= budget.rollouts:
            break
        if (v := run(name, ctrl)) is not None:
            return v
    blocks = -(-horizon // budget.hold)
    n_act = len(ACTIONS)
    while len(tried) < budget.rollouts:
        elite = sorted(tried, key=lambda t: t.closest)[:budget.elite]
        probs = np.full((blocks, n_act), 1e-9)
        for e in elite:
            held = np.asarray(e.actions[::budget.hold][:blocks], dtype=np.int64)
            probs[np.arange(len(held)), held] += 1.0
            probs[len(held):, :] += 1.0 / n_act  # a short (ended) elite says nothing later on
        probs /= probs.sum(1, keepdims=True)
        probs = (1 - budget.smoothing) * probs + budget.smoothing / n_act
        for _ in range(min(budget.population, budget.rollouts - len(tried))):
            cum = probs.cumsum(1)
            draw = (rng.random((blocks, 1)) > cum).sum(1)
            seq = np.repeat(np.minimum(draw, n_act - 1), budget.hold)[:horizon]
            if (v := run('cem', open_loop(seq.tolist()))) is not None:
                return v
    return Verdict(False, '', len(tried), best)


@dataclass(frozen=True)
class Options:
    """One oracle run: the lander-eval cells and strategies, episodes, budget, output."""

    envs: tuple[str, ...] = ('gym',)
    scenarios: tuple[str, ...] = ('shoves', 'gusts')
    policies: tuple[str, ...] = le.POLICIES
    strategies: tuple[str, ...] = ('rl-only', 'plan-mi')
    episodes: int = 30
    seed: int = 30000
    lam: float = 0.2
    record_episodes: int = 200
    budget: OracleBudget = OracleBudget()
    out: Path = Path('out/lander_oracle')
    progress: bool = True


def _cell_row(key: dict[str, Any], verdicts: list[dict[str, Any]], judged: int, back: int,
              episodes: int) -> dict[str, Any]:
    found = [v for v in verdicts if v['found']]
    lost = [v for v in verdicts if not v['found']]
    recoverable = back + len(found)
    return {**key, 'episodes': episodes, 'judged': judged, 'back_inside': back,
            'searched': len(verdicts), 'found': len(found),
            'found_kicked': sum(v['kicked'] for v in found),
            'recoverable': recoverable,
            'recoverable_share': recoverable / judged if judged else math.nan,
            'back_share': back / judged if judged else math.nan,
            'back_share_of_recoverable': back / recoverable if recoverable else math.nan,
            **{f'unrecoverable_{k}': sum(v['ended'] == k for v in lost) for k in le.ENDINGS},
            'mean_rollouts': (float(np.mean([v['rollouts'] for v in verdicts]))
                              if verdicts else math.nan)}


def evaluate(env_kind: str, options: Options, progress: Any = None,
             excursion_rows: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Play the cells of one env, search every unrecovered judged excursion; one row per cell."""
    env = make_env(env_kind)
    model = le.lander_model(env, env_kind, options.lam)
    cfg = le.EvalConfig(lam=options.lam)
    seeds_ = [options.seed + i for i in range(options.episodes)]
    loaded = {name: le.load_policy(env, env_kind, name)
              for name in dict.fromkeys((*options.policies, 'heuristic'))}
    loaded['heuristic'] = heuristic_policy(env)
    rows: list[dict[str, Any]] = []
    for sc_name in options.scenarios:
        scenario = le.SCENARIOS[sc_name]
        store = None
        if any(s.startswith('plan') for s in options.strategies):
            store = le.record_transitions(
                env, [loaded[p] for p in options.policies], scenario,
                episodes=options.record_episodes, seed=options.seed + 500_000)
        for pol_name in options.policies:
            for strategy in options.strategies:
                stab = le.make_stabilizer(strategy, model, store, cfg)
                key = {'env': env_kind, 'scenario': sc_name, 'policy': pol_name,
                       'strategy': strategy}
                verdicts: list[dict[str, Any]] = []
                judged = back = 0
                for seed in seeds_:
                    log = ActionLog(env)
                    row = le.play(log, loaded[pol_name], stab, scenario, seed, model)
                    outcome = row['outcome']
                    for e in row['excursion_log']:
                        if e.ended == 'superseded':
                            continue
                        judged += 1
                        if e.recovered:
                            back += 1
                            continue
                        ended = le.endings([e], outcome)
                        t0 = time.perf_counter()
                        v = search(env, model, scenario, seed, log.actions, log.states,
                                   e.start, loaded, options.budget, options.lam)
                        verdicts.append({
                            **key, 'seed': seed, 'start': e.start, 'steps_outside': e.steps,
                            'ended': next(k for k, n in ended.items() if n),
                            'found': v.found, 'by': v.by, 'rollouts': v.rollouts,
                            'closest': v.closest, 'steps_to_z': v.steps, 'kicked': v.kicked,
                            'seconds': time.perf_counter() - t0,
                            'actions': ''.join(map(str, v.actions))})
                    if progress is not None:
                        progress.update(1)
                        progress.set_postfix_str(
                            f'{env_kind}/{sc_name}/{pol_name}/{strategy} searched '
                            f'{len(verdicts)} found {sum(v["found"] for v in verdicts)}')
                if excursion_rows is not None:
                    excursion_rows += verdicts
                rows.append(_cell_row(key, verdicts, judged, back, len(seeds_)))
    env.close()
    return rows


def _pct(x: float) -> str:
    return 'n/a' if math.isnan(x) else f'{100 * x:.0f}%'


def _share(n: int, d: int) -> str:
    return _pct(n / d if d else math.nan)


def markdown(rows: list[dict[str, Any]]) -> str:
    """Return the per-cell table and the totals per strategy."""
    lines = ['| env | scenario | policy | strategy | judged | back inside | oracle: recoverable '
             '(found by search) | back inside of recoverable | unrecoverable: crash / landed '
             '/ timeout / left |', '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(
            f'| {r["env"]} | {r["scenario"]} | {r["policy"]} | {r["strategy"]} | {r["judged"]} '
            f'| {r["back_inside"]} ({_pct(r["back_share"])}) | {r["recoverable"]} '
            f'({_pct(r["recoverable_share"])}; +{r["found"]}, {r["found_kicked"]} kicked) | '
            f'**{_pct(r["back_share_of_recoverable"])}** | {r["unrecoverable_crash"]} / '
            f'{r["unrecoverable_landed"]} / {r["unrecoverable_timeout"]} / '
            f'{r["unrecoverable_left"]} |')
    lines += ['', '| strategy | judged | back inside | recoverable | back inside of recoverable '
              '| cells >= 95% of recoverable |', '|---|---|---|---|---|---|']
    for strat in dict.fromkeys(r['strategy'] for r in rows):
        sel = [r for r in rows if r['strategy'] == strat]
        judged = sum(r['judged'] for r in sel)
        back = sum(r['back_inside'] for r in sel)
        rec = sum(r['recoverable'] for r in sel)
        ok = sum(1 for r in sel if math.isnan(r['back_share_of_recoverable'])
                 or r['back_share_of_recoverable'] >= 0.95)
        lines.append(f'| {strat} | {judged} | {back} ({_share(back, judged)}) '
                     f'| {rec} ({_share(rec, judged)}) | '
                     f'{_pct(back / rec if rec else math.nan)} | {ok} of {len(sel)} |')
    return '\n'.join(lines)


def found_by_markdown(excursions: list[dict[str, Any]]) -> str:
    """Return which candidate found the recoveries (seeds vs the search)."""
    found = [e for e in excursions if e['found']]
    counts: dict[str, int] = {}
    for e in found:
        counts[e['by']] = counts.get(e['by'], 0) + 1
    parts = ', '.join(f'{k} {n}' for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    return f'found by: {parts or "none"} (of {len(found)} found, {len(excursions)} searched)'


def plot(path: Path, rows: list[dict[str, Any]]) -> None:
    """Per cell and strategy: share back inside, share oracle-recoverable, back of recoverable."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    labels = [f'{r["env"]}\n{r["scenario"]}\n{r["policy"]}\n{r["strategy"]}' for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.8 * len(rows) + 2), 4.2), dpi=80)
    w = 0.27
    ax.bar(x - w, [r['back_share'] for r in rows], w, label='back inside (of judged)',
           color='tab:blue')
    ax.bar(x, [r['recoverable_share'] for r in rows], w, label='oracle-recoverable (of judged)',
           color='tab:green')
    ax.bar(x + w, [r['back_share_of_recoverable'] for r in rows], w,
           label='back inside of recoverable', color='tab:purple')
    ax.axhline(0.95, color='tab:red', ls='--', lw=0.8, label='goal 95%')
    ax.set_ylim(0, 1.05)
    ax.set_xticks(x, labels, fontsize=6)
    ax.legend(fontsize=7, loc='lower right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(options: Options) -> str:
    """Run the oracle over the cells; write CSVs, table and figure to ``out``; return the text.

    Raises ``ConfigError`` for an unknown env, scenario, policy or strategy, ``OSError`` for
    unwritable output.
    """
    from selfstab_ros.extras import tqdm

    for name, given, allowed in (('env', options.envs, ENV_KINDS),
                                 ('scenario', options.scenarios, le.SCENARIOS),
                                 ('policy', options.policies, le.POLICIES),
                                 ('strategy', options.strategies, le.ALL_STRATEGIES)):
        for g in given:
            if g not in allowed:
                raise ConfigError(f'unknown {name} {g!r}; choose from {list(allowed)}')
    t0 = time.perf_counter()
    total = (len(options.envs) * len(options.scenarios) * len(options.policies)
             * len(options.strategies) * options.episodes)
    progress = tqdm(total=total, disable=not options.progress, unit='ep', mininterval=10.0,
                    desc='lander-oracle', file=sys.stderr)
    rows: list[dict[str, Any]] = []
    excursions: list[dict[str, Any]] = []
    for env_kind in options.envs:
        rows += evaluate(env_kind, options, progress, excursions)
    progress.close()
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    le.write_csv(out / 'lander_oracle.csv', rows)
    le.write_csv(out / 'lander_oracle_excursions.csv', excursions)
    plot(out / 'lander_oracle.png', rows)
    b = options.budget
    text = (f'# Lander oracle: lambda {options.lam}, {options.episodes} episodes per cell '
            f'(seeds {options.seed}..{options.seed + options.episodes - 1}); budget '
            f'{b.rollouts} rollouts x {b.horizon} steps, hold {b.hold}, cross-entropy '
            f'{b.population}/{b.elite}\n\n{markdown(rows)}\n\n{found_by_markdown(excursions)}\n\n'
            f'run time {time.perf_counter() - t0:.0f} s\n')
    (out / 'lander_oracle.md').write_text(text, encoding='utf-8')
    return text
