"""``selfstab train maze``: train the maze Q-table and record Omega and Psi (paper 3.2.1).

Writes ``<out>/maze_<layout>_qtable.npz`` and ``<out>/maze_<layout>_model.npz`` and prints the
learned Omega in the shape of the paper's Table 1.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import yaml

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.learning.qlearning import QLearningConfig, TrainingResult, train
from selfstab_ros.worlds.maze import load_layout


@functools.cache
def default_config() -> Path:
    """The shipped hyperparameter YAML, looked up (:func:`selfstab_ros.resources.find`) on use.

    Raises:
        ResourceNotFoundError: it is nowhere; the message lists where it looked.

    """
    return resources.find('config/maze_training.yaml')


def default_out() -> Path:
    """Where ``selfstab train maze`` writes by default: the shipped models' folder."""
    return resources.models_dir()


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


@dataclass(frozen=True)
class TrainedLayout:
    """One trained layout: the training result and the two files written."""

    result: TrainingResult
    qtable_path: Path
    model_path: Path


def train_layout(name: str, config: QLearningConfig, out: str | Path, *,
                 progress: bool = False) -> TrainedLayout:
    """Train the layout ``name`` (or layout file) and write its Q-table and model into ``out``."""
    layout = load_layout(name)
    bar = None
    if progress:
        from selfstab_ros.extras import tqdm

        def bar(it, _name=layout.name):  # type: ignore[no-untyped-def]
            return tqdm(it, desc=f'train {_name}', unit='ep', leave=False)
    result = train(layout, config, bar)
    base = Path(out)
    base.mkdir(parents=True, exist_ok=True)
    q_path, m_path = artifact_paths(base, layout.name)
    result.qtable.save(q_path)
    result.model.save(m_path)
    return TrainedLayout(result, q_path, m_path)
