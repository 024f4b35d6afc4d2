"""``selfstab train maze``: train the maze Q-table and record Omega and Psi (paper 3.2.1).

Writes ``<out>/maze_<layout>_qtable.npz`` and ``<out>/maze_<layout>_model.npz`` and prints the
learned Omega in the shape of the paper's Table 1.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import yaml

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.learning.qlearning import QLearningConfig, TrainingResult, train
from selfstab_ros.worlds.maze import load_layout

DEFAULT_CONFIG = resources.find('config/maze_training.yaml')
DEFAULT_OUT = resources.find('config/models')


def load_config(path: str | Path) -> QLearningConfig:
    """Read the hyperparameter YAML file.

    Raises:
        ConfigError: unreadable file, bad YAML, unknown keys or bad values.

    """
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding='utf-8'))
    except OSError as exc:
        raise ConfigError(f'cannot read training config {p}: {exc}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'training config {p} is not valid YAML: {exc}') from None
    try:
        return QLearningConfig.from_mapping(data or {})
    except ConfigError as exc:
        raise ConfigError(f'{p}: {exc}') from None


def artifact_paths(out: str | Path, layout: str) -> tuple[Path, Path]:
    """Return the (Q-table, SafetyModel) file paths for a layout."""
    base = Path(out)
    return base / f'maze_{layout}_qtable.npz', base / f'maze_{layout}_model.npz'


def summary(result: TrainingResult) -> str:
    """Return the training summary printed after a run, with Omega as the paper's Table 1."""
    omega = result.model.omega
    probs = omega.probabilities()
    tail = result.returns[-100:]
    lines = [f'layout {result.model.metadata["layout"]}: {len(result.returns)} episodes, '
             f'{int(omega.transitions.sum())} transitions, |Psi| = {len(result.model.visited)}, '
             f'mean return of the last {len(tail)} episodes {sum(tail) / len(tail):.1f}, '
             f'greedy policy optimal from {100 * result.optimal_fraction:.0f}% of start cells',
             '', 'Omega (paper Table 1 shape):', omega.table(), '',
             'P(sigma | a) of the intended move: ' + ', '.join(
                 f'{name} {probs[a, j]:.2f}' for a, (name, j) in
                 enumerate(zip(omega.actions, (1, 0, 2, 3))))]
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Train one or both layouts and write their artifacts; return the exit code."""
    parser = argparse.ArgumentParser(prog='selfstab train maze', description=__doc__)
    parser.add_argument('--layout', default='both',
                        help='open, walls, both, or a layout file path (default both)')
    parser.add_argument('--config', default=str(DEFAULT_CONFIG), help='hyperparameter YAML')
    parser.add_argument('--out', default=str(DEFAULT_OUT), help='output directory')
    parser.add_argument('--seed', type=int, default=None, help='override the config seed')
    parser.add_argument('--episodes', type=int, default=None, help='override the episodes')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        config = load_config(args.config)
        overrides = {k: v for k, v in (('seed', args.seed), ('episodes', args.episodes))
                     if v is not None}
        if overrides:
            config = QLearningConfig(**{**config.__dict__, **overrides})
        names = ['open', 'walls'] if args.layout == 'both' else [args.layout]
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for name in names:
            layout = load_layout(name)
            progress = None
            if not args.no_progress:
                from tqdm import tqdm

                def progress(it, _name=layout.name):  # type: ignore[no-untyped-def]
                    return tqdm(it, desc=f'train {_name}', unit='ep', leave=False)
            result = train(layout, config, progress)
            q_path, m_path = artifact_paths(out, layout.name)
            result.qtable.save(q_path)
            result.model.save(m_path)
            print(summary(result))
            print(f'wrote {q_path} and {m_path}\n')
    except SelfStabError as exc:
        print(f'selfstab train maze: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
