"""``selfstab train lander``: train the lander DQN and record Omega and Psi while it learns.

Writes to ``--out`` (default ``out/lander``), for ``--env gym`` (LunarLander-v3) or ``bullet``:
``lander_<env>_dqn.npz`` (the policy, loadable by :class:`MlpPolicy`),
``lander_<env>_safety.npz`` (the SafetyModel: Omega and Psi), ``lander_<env>_curve.png``,
``lander_<env>_episodes.csv``, ``lander_<env>_omega.md`` (Table 2) and
``lander_<env>_summary.json`` (scores over the evaluation seeds, run time, hyperparameters).
"""
from __future__ import annotations

import copy
import csv
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.learning.dqn import DqnAgent, DqnConfig
from selfstab_ros.learning.lander_envs import (
    heuristic_policy,
    legitimate_region,
    make_env,
)
from selfstab_ros.learning.lander_rollout import evaluate
from selfstab_ros.learning.lander_safety import (
    LanderRecorder,
    PhysicsCheck,
    physics_checks,
    table2,
)
from selfstab_ros.learning.mlp_policy import MlpPolicy


def config_path() -> Path:
    """Return the training YAML (:func:`selfstab_ros.resources.find`: checkout or install)."""
    return resources.find('config/lander_training.yaml')


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_config(path: Path, env: str, *, quick: bool = False) -> dict[str, Any]:
    """Return the section for ``env`` of the YAML file, with ``quick`` overrides if asked.

    Raises:
        ConfigError: the file is missing, not YAML, or lacks the section.

    """
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f'cannot read training config {path}: {exc}') from None
    if not isinstance(data, dict) or not isinstance(data.get(env), dict):
        raise ConfigError(f'{path} has no section {env!r}')
    section = data[env]
    if quick:
        section = _merge(section, data.get('quick') or {})
    return section


def dqn_config(section: dict[str, Any]) -> DqnConfig:
    """Build the DqnConfig from a config section's ``dqn`` mapping."""
    raw = dict(section.get('dqn') or {})
    if 'hidden' in raw:
        raw['hidden'] = tuple(int(h) for h in raw['hidden'])
    try:
        return DqnConfig(**raw)
    except TypeError as exc:
        raise ConfigError(f'bad dqn options {sorted(raw)}: {exc}') from None


def train(env_kind: str, section: dict[str, Any], seed: int, *,
          progress: bool = True) -> dict[str, Any]:
    """Train; return the policy, the SafetyModel, the episode log and validation points."""
    from selfstab_ros.extras import tqdm

    cfg = dqn_config(section)
    total = int(section['total_steps'])
    env = make_env(env_kind)
    val_env = make_env(env_kind)
    legit = legitimate_region(env)
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    agent = DqnAgent(env.observation_space.shape[0], int(env.action_space.n), cfg, rng)
    omega_cfg, psi_cfg = section.get('omega') or {}, section.get('psi') or {}
    recorder = LanderRecorder(dead_band=float(omega_cfg.get('dead_band', 1e-4)),
                              psi_every=int(psi_cfg.get('every', 5)),
                              psi_max=int(psi_cfg.get('max_states', 20_000)),
                              psi_start_step=int(psi_cfg.get('start_step', 0)), seed=seed)
    val_seeds = range(int(section['validation_seed']),
                      int(section['validation_seed']) + int(section['validation_episodes']))
    eval_every = int(section['eval_every'])
    episodes: list[tuple[int, int, float]] = []
    validation: list[tuple[int, float]] = []
    best: tuple[float, list[tuple[np.ndarray, np.ndarray]]] | None = None
    state, _ = env.reset(seed=seed)
    ep_return, ep_len = 0.0, 0
    bar = tqdm(total=total, disable=not progress, mininterval=5.0, unit='step',
               desc=f'DQN {env_kind}', file=sys.stderr)
    for step in range(1, total + 1):
        s = np.asarray(state, dtype=np.float64)
        action = agent.act(s)
        state, reward, terminated, truncated, _ = env.step(action)
        s2 = np.asarray(state, dtype=np.float64)
        agent.observe(s, action, float(reward), s2, bool(terminated))
        recorder.add(s, action, s2)
        ep_return += float(reward)
        ep_len += 1
        if terminated or truncated:
            episodes.append((step, ep_len, ep_return))
            recorder.flush()
            state, _ = env.reset()
            ep_return, ep_len = 0.0, 0
            recent = [r for _, _, r in episodes[-100:]]
            bar.set_postfix(ep=len(episodes), mean100=f'{np.mean(recent):.1f}',
                            eps=f'{agent.epsilon():.2f}', refresh=False)
        if step % eval_every == 0 or step == total:
            policy = MlpPolicy(agent.online)
            score = float(np.mean(evaluate(val_env, policy, val_seeds)))
            validation.append((step, score))
            if best is None or score > best[0]:
                best = (score, [(w.copy(), b.copy()) for w, b in agent.online])
        bar.update(1)
    bar.close()
    recorder.flush()
    if best is None:  # the last step always validates
        raise RuntimeError('best is unset: the last step always validates')
    return {'best_layers': best[1], 'best_validation': best[0], 'episodes': episodes,
            'validation': validation, 'recorder': recorder, 'legitimate': legit,
            'config': cfg}


def plot_curve(path: Path, episodes: list[tuple[int, int, float]],
               validation: list[tuple[int, float]], title: str) -> None:
    """Write the learning curve: episode returns, their 100-episode mean, validation scores."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=90)
    if episodes:
        steps = np.asarray([e[0] for e in episodes])
        returns = np.asarray([e[2] for e in episodes])
        ax.plot(steps, returns, '.', ms=2, alpha=0.3, color='tab:blue', label='episode return')
        window = np.convolve(returns, np.ones(100) / 100, mode='valid') if len(returns) >= 100 \
            else np.cumsum(returns) / np.arange(1, len(returns) + 1)
        ax.plot(steps[len(steps) - len(window):], window, color='tab:blue',
                label='mean of last 100')
    if validation:
        v = np.asarray(validation)
        ax.plot(v[:, 0], v[:, 1], 'o-', color='tab:orange', ms=3, label='greedy validation')
    ax.axhline(200, color='grey', lw=0.8, ls='--')
    ax.set_xlabel('environment steps')
    ax.set_ylabel('return')
    ax.set_ylim(-600, 330)
    ax.set_title(title)
    ax.legend(loc='lower right', fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def summarize(scores: np.ndarray) -> dict[str, Any]:
    """Return mean, std, min, max and the 95% bootstrap CI of the mean of ``scores``."""
    rng = np.random.default_rng(0)
    boots = rng.choice(scores, (2000, len(scores)), replace=True).mean(axis=1)
    return {'mean': float(np.mean(scores)), 'std': float(np.std(scores)),
            'min': float(np.min(scores)), 'max': float(np.max(scores)),
            'ci95': [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))],
            'n': int(len(scores)), 'solved_fraction': float(np.mean(scores >= 200))}


def evaluate_saved(policy_path: Path, env_kind: str, first_seed: int,
                   episodes: int) -> dict[str, Any]:
    """Return the scores of a saved policy and of the heuristic over the evaluation seeds."""
    policy = MlpPolicy.load(policy_path)
    env = make_env(env_kind)
    seeds = range(first_seed, first_seed + episodes)
    return {'env': env_kind, 'seeds': [seeds.start, seeds.stop - 1],
            'dqn': summarize(evaluate(env, policy, seeds)),
            'heuristic': summarize(evaluate(env, heuristic_policy(env), seeds))}


@dataclass(frozen=True)
class Options:
    """One training run: env kind, seed (None: the YAML's), output folder, config, length."""

    env: str = 'gym'
    seed: int | None = None
    out: Path = Path('out/lander')
    config: Path | None = None
    quick: bool = False
    total_steps: int | None = None
    progress: bool = True


@dataclass(frozen=True)
class Trained:
    """What a training run wrote (``prefix``_*) and measured: its summary and Omega checks."""

    prefix: Path
    train_seconds: float
    summary: dict[str, Any]
    checks: tuple[PhysicsCheck, ...]
    omega_table: str

    def to_text(self) -> str:
        """Return the report the command prints: scores, physics checks, Table 2, files."""
        s, d = self.summary, self.summary['dqn_eval']
        lines = [f'{s["env"]}: trained {s["total_steps"]} steps in {self.train_seconds:.0f} s; '
                 f'DQN mean {d["mean"]:.1f} +- {d["std"]:.1f} over {d["n"]} episodes '
                 f'(95% CI {d["ci95"][0]:.1f}..{d["ci95"][1]:.1f})']
        if 'heuristic_eval' in s:
            h = s['heuristic_eval']
            lines.append(f'heuristic mean {h["mean"]:.1f} +- {h["std"]:.1f} over {h["n"]} '
                         'episodes')
        for c in self.checks:
            lines.append(f'  {"OK " if c.holds else "NO "} {c.claim}: P={c.p_expected:.2f} vs '
                         f'{c.p_opposite:.2f}')
        lines.append(self.omega_table)
        lines.append(f'wrote {self.prefix}_*.{{npz,png,csv,md,json}}')
        return '\n'.join(lines)


def run(options: Options) -> Trained:
    """Train, record Omega and Psi, evaluate, and write the files under ``options.out``.

    Raises ``ConfigError`` for a bad training YAML and ``OSError`` for unwritable output.
    """
    section = load_config(options.config or config_path(), options.env, quick=options.quick)
    if options.total_steps is not None:
        section['total_steps'] = options.total_steps
    seed = int(section.get('seed', 0) if options.seed is None else options.seed)
    options.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = train(options.env, section, seed, progress=options.progress)
    train_time = time.perf_counter() - t0
    prefix = options.out / f'lander_{options.env}'
    meta = {'env': options.env, 'seed': seed, 'total_steps': int(section['total_steps']),
            'best_validation': result['best_validation'], 'quick': options.quick}
    policy = MlpPolicy(result['best_layers'], actions=('noop', 'left', 'main', 'right'),
                       metadata=meta)
    policy.save(f'{prefix}_dqn.npz')
    policy = MlpPolicy.load(f'{prefix}_dqn.npz')
    recorder = result['recorder']
    model = recorder.model(result['legitimate'], metadata=meta)
    model.save(f'{prefix}_safety.npz')
    env = make_env(options.env)
    eval_seeds = range(int(section['eval_seed']),
                       int(section['eval_seed']) + int(section['eval_episodes']))
    t1 = time.perf_counter()
    summary: dict[str, Any] = {
        'env': options.env, 'seed': seed, 'train_seconds': round(train_time, 1),
        'total_steps': int(section['total_steps']), 'episodes': len(result['episodes']),
        'validation': result['validation'], 'dqn': result['config'].__dict__,
        'omega_transitions': int(model.omega.transitions.sum()),
        'psi_states': len(model.visited),
        'eval_seeds': [eval_seeds.start, eval_seeds.stop - 1],
        'dqn_eval': summarize(evaluate(env, policy, eval_seeds)),
    }
    summary['heuristic_eval'] = summarize(evaluate(env, heuristic_policy(env), eval_seeds))
    summary['eval_seconds'] = round(time.perf_counter() - t1, 1)
    checks = physics_checks(model.omega)
    summary['physics_checks'] = {c.claim: {'holds': c.holds, 'p_expected': c.p_expected,
                                           'p_opposite': c.p_opposite} for c in checks}
    with open(f'{prefix}_episodes.csv', 'w', newline='', encoding='utf-8') as fh:
        writer = csv.writer(fh)
        writer.writerow(['episode', 'end_step', 'length', 'return'])
        for i, (step, length, ret) in enumerate(result['episodes']):
            writer.writerow([i, step, length, f'{ret:.3f}'])
    Path(f'{prefix}_omega.md').write_text(
        f'Omega of the {options.env} lander, {summary["omega_transitions"]} training '
        f'transitions: count (P(sigma | a))\n\n' + table2(model.omega) + '\n\n'
        'All attributes:\n\n' + table2(model.omega, model.state_names) + '\n',
        encoding='utf-8')
    Path(f'{prefix}_summary.json').write_text(json.dumps(summary, indent=2) + '\n',
                                              encoding='utf-8')
    plot_curve(Path(f'{prefix}_curve.png'), result['episodes'], result['validation'],
               f'DQN on {"LunarLander-v3" if options.env == "gym" else "PyBullet lander"}'
               f' (seed {seed})')
    return Trained(prefix, train_time, summary, checks, table2(model.omega))
