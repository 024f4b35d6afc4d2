"""Modified Q-learning (paper 3.2.1): epsilon-greedy tabular Q-learning recording Omega and Psi.

The robot trains inside the safe square only (the training space is the safe space, paper 3):
the square's boundary is the fence of the training arena, so a move across it is blocked like a
wall (state change (0, 0)); that is where the (0, 0) column of the paper's Table 1 comes from in
a maze without walls. Every transition is counted in Omega and every cell visited joins Psi.

``QTable`` is the learned policy as a file: ``QTable.load(path)``, ``.action(state)`` (None when
the state has no row, i.e. was never trained on), ``.save(path)``; ``.npz`` without pickle.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, ModelFormatError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.npzfile import NpzReader, read_npz, write_npz
from selfstab_ros.worlds.maze import (
    ACTIONS,
    MOVES,
    Cell,
    MazeLayout,
    bfs_distances,
    maze_safety_model,
)

QTABLE_FORMAT = 'selfstab-qtable'
QTABLE_VERSION = 1


class QTable:
    """Q-values for the states the robot was trained on, one row of n_A values per state.

    Args:
        states: (n, dim) integer states, one per row, no repeats.
        values: (n, n_A) finite Q-values.
        actions: action names, in index order.
        metadata: JSON-serialisable facts (layout, seed, ...).

    """

    def __init__(self, states: Any, values: Any, actions: Iterable[str] = ACTIONS,
                 metadata: Mapping[str, Any] | None = None) -> None:
        """Validate and index the rows."""
        self.actions = tuple(str(a) for a in actions)
        s = np.asarray(states)
        v = np.asarray(values, dtype=np.float64)
        if s.ndim != 2 or s.shape[0] == 0 or not np.issubdtype(s.dtype, np.integer):
            raise ModelFormatError(f'Q-table states must be a non-empty (n, dim) integer array, '
                                   f'got shape {s.shape} of {s.dtype}')
        if v.shape != (s.shape[0], len(self.actions)):
            raise ModelFormatError(f'Q-table values have shape {v.shape}, expected '
                                   f'{(s.shape[0], len(self.actions))}')
        if not np.all(np.isfinite(v)):
            raise ModelFormatError('Q-table values hold a NaN or infinite value')
        self.states = s.astype(np.int64)
        self.values = v
        self.metadata = dict(metadata or {})
        self._rows = {tuple(int(x) for x in row): i for i, row in enumerate(self.states)}
        if len(self._rows) != self.states.shape[0]:
            raise ModelFormatError('Q-table states repeat a state')
        self._best = [int(np.argmax(row)) for row in self.values]

    def __len__(self) -> int:
        return self.states.shape[0]

    @property
    def dim(self) -> int:
        """State dimension."""
        return self.states.shape[1]

    def _key(self, state: Any) -> tuple[int, ...] | None:
        try:
            arr = np.asarray(state, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return None
        if arr.shape[0] != self.dim or not np.all(np.isfinite(arr)) or np.any(
                arr != np.round(arr)):
            return None
        return tuple(int(x) for x in arr)

    def row(self, state: Any) -> NDArray[np.float64] | None:
        """Return the Q-values of a state, or None when it has no row."""
        key = self._key(state)
        index = None if key is None else self._rows.get(key)
        return None if index is None else self.values[index].copy()

    def action(self, state: Any) -> int | None:
        """Return ``argmax_a Q(state, a)`` (paper eq. 5; ties to the lower index), or None.

        None means the state has no row (never trained on, not an integer state, wrong length):
        the caller decides (the paper's RL-only robot moves at random).
        """
        key = self._key(state)
        index = None if key is None else self._rows.get(key)
        return None if index is None else self._best[index]

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the table to ``path`` (``.npz``, no pickle), atomically; return the path."""
        header = {'format': QTABLE_FORMAT, 'version': QTABLE_VERSION,
                  'actions': list(self.actions), 'metadata': self.metadata}
        return write_npz(path, header, {'states': self.states, 'values': self.values},
                         what='Q-table')

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> QTable:
        """Read a table written by :meth:`save`.

        Raises:
            ModelFormatError: the file is missing, not a Q-table, corrupt, truncated, of another
                version or inconsistent; the message names the file and the problem.

        """
        def build(reader: NpzReader) -> QTable:
            reader.require(('header', 'states', 'values'))
            header = reader.header(QTABLE_FORMAT, (QTABLE_VERSION,))
            states, values = reader.read('states'), reader.read('values')
            try:
                return cls(states, values, header['actions'], header.get('metadata'))
            except ModelFormatError as exc:
                raise reader.fail(str(exc)) from None
            except (KeyError, TypeError, ValueError) as exc:
                raise reader.fail(f'inconsistent Q-table contents: {exc}') from None

        return read_npz(path, 'Q-table', build)


@dataclass(frozen=True)
class QLearningConfig:
    """Hyperparameters of the modified Q-learning (``config/maze_training.yaml``).

    Attributes:
        seed: seeds the start cells and the exploration.
        episodes: training episodes.
        step_limit: steps after which a training episode is cut off.
        alpha: learning rate.
        gamma: discount factor.
        epsilon_start: exploration rate of the first episode.
        epsilon_end: exploration rate once the decay is over.
        epsilon_decay_episodes: episodes over which epsilon falls linearly.
        q_init: initial Q-value of every state-action pair.
        goal_reward: reward for reaching the goal.
        step_reward: reward of every other step (all training steps are in the safe square).

    """

    seed: int = 7
    episodes: int = 3000
    step_limit: int = 200
    alpha: float = 0.5
    gamma: float = 0.95
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay_episodes: int = 1500
    q_init: float = 0.0
    goal_reward: float = 1000.0
    step_reward: float = -1.0

    def __post_init__(self) -> None:
        checks = [
            (self.episodes >= 1, 'episodes must be >= 1'),
            (self.step_limit >= 1, 'step_limit must be >= 1'),
            (0.0 < self.alpha <= 1.0, 'alpha must be in (0, 1]'),
            (0.0 <= self.gamma <= 1.0, 'gamma must be in [0, 1]'),
            (0.0 <= self.epsilon_end <= self.epsilon_start <= 1.0,
             'need 0 <= epsilon_end <= epsilon_start <= 1'),
            (self.epsilon_decay_episodes >= 0, 'epsilon_decay_episodes must be >= 0'),
            (all(np.isfinite([self.q_init, self.goal_reward, self.step_reward])),
             'q_init and rewards must be finite'),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f'Q-learning config: {message} (got {self})')

    @classmethod
    def from_mapping(cls, data: Any) -> QLearningConfig:
        """Build from a YAML mapping, rejecting unknown keys and non-numbers by name."""
        if not isinstance(data, Mapping):
            raise ConfigError(f'Q-learning config must be a mapping, got {data!r}')
        known = {f.name: f.type for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f'unknown Q-learning config keys {unknown}; known: {sorted(known)}')
        values: dict[str, Any] = {}
        for key, value in data.items():
            want_int = known[key] == 'int'
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    want_int and not float(value).is_integer()):
                raise ConfigError(f'Q-learning config {key}: {value!r} is not '
                                  f'{"an integer" if want_int else "a number"}')
            values[key] = int(value) if want_int else float(value)
        return cls(**values)

    def epsilon(self, episode: int) -> float:
        """Exploration rate of a 0-based episode."""
        if episode >= self.epsilon_decay_episodes:
            return self.epsilon_end
        frac = episode / self.epsilon_decay_episodes
        return self.epsilon_start + frac * (self.epsilon_end - self.epsilon_start)


@dataclass(frozen=True)
class TrainingResult:
    """What training produced.

    Attributes:
        qtable: the Q-table over the visited safe cells.
        model: the SafetyModel with the recorded Omega and Psi.
        returns: the return of every training episode.
        optimal_fraction: share of safe start cells from which the greedy policy reaches the goal
            in the fewest possible steps (within the safe square).

    """

    qtable: QTable
    model: SafetyModel
    returns: tuple[float, ...]
    optimal_fraction: float


def _training_move(layout: MazeLayout, cell: Cell, action: int) -> Cell:
    """A move inside the fenced safe square: walls and the fence block it."""
    nxt = layout.move(cell, action)
    return nxt if layout.is_safe(nxt) else cell


def train(layout: MazeLayout, config: QLearningConfig,
          progress: Callable[[Iterable[int]], Iterable[int]] | None = None) -> TrainingResult:
    """Run the modified Q-learning on a layout; deterministic for a given config.

    ``progress`` wraps the episode range (e.g. ``tqdm``).
    """
    rng = np.random.default_rng(config.seed)
    q = np.full((layout.rows + 2, layout.cols + 2, len(ACTIONS)), config.q_init)
    starts = [c for c in layout.safe_cells if c != layout.goal]
    n_starts = len(starts)
    acts: list[int] = []
    deltas: list[Cell] = []
    visited: set[Cell] = set()
    returns: list[float] = []
    alpha, gamma = config.alpha, config.gamma
    episodes: Iterable[int] = range(config.episodes)
    if progress is not None:
        episodes = progress(episodes)
    for episode in episodes:
        eps = config.epsilon(episode)
        # Draw this episode's uniforms up front: one numpy call instead of one per step.
        uniforms = rng.random((config.step_limit, 2))
        cell = starts[int(rng.random() * n_starts)]
        visited.add(cell)
        total = 0.0
        for t in range(config.step_limit):
            r, c = cell
            if uniforms[t, 0] < eps:
                a = int(uniforms[t, 1] * 4)
            else:
                a = int(np.argmax(q[r, c]))
            nxt = _training_move(layout, cell, a)
            acts.append(a)
            deltas.append((nxt[0] - r, nxt[1] - c))
            visited.add(nxt)
            if nxt == layout.goal:
                reward, target = config.goal_reward, config.goal_reward
            else:
                reward = config.step_reward
                target = reward + gamma * float(np.max(q[nxt[0], nxt[1]]))
            q[r, c, a] += alpha * (target - q[r, c, a])
            total += reward
            cell = nxt
            if nxt == layout.goal:
                break
        returns.append(total)
    model = maze_safety_model(layout)
    model.omega.record_many(np.asarray(acts, dtype=np.int64),
                            np.asarray(deltas, dtype=np.float64).reshape(-1, 2))
    model.visited.add_many(np.asarray(sorted(visited), dtype=np.float64))
    model.metadata = {'layout': layout.name, 'trainer': 'modified Q-learning (paper 3.2.1)',
                      'config': asdict(config), 'transitions': len(acts)}
    cells = sorted(visited)
    qtable = QTable(np.asarray(cells, dtype=np.int64),
                    np.asarray([q[r, c] for r, c in cells]), ACTIONS,
                    {'layout': layout.name, 'config': asdict(config)})
    return TrainingResult(qtable, model, tuple(returns), optimal_fraction(layout, qtable))


def optimal_fraction(layout: MazeLayout, qtable: QTable) -> float:
    """Share of non-goal safe cells whose greedy-policy route to the goal is a shortest one.

    Routes stay inside the safe square (as in training); the optimum is a BFS from the goal.
    """
    inner = MazeLayout(layout.name, layout.rows, layout.cols, layout.safe_low, layout.safe_high,
                       layout.goal, layout.walls | _fence(layout))
    best = bfs_distances(inner, [layout.goal])
    starts = [c for c in layout.safe_cells if c != layout.goal]
    good = 0
    for start in starts:
        cell, steps = start, 0
        while cell != layout.goal and steps <= 4 * len(starts):
            a = qtable.action(cell)
            if a is None:
                break
            cell = _training_move(layout, cell, a)
            steps += 1
        good += int(cell == layout.goal and steps == best[start])
    return good / len(starts)


def _fence(layout: MazeLayout) -> frozenset[tuple[Cell, Cell]]:
    """Walls between the safe square and the ring (the training arena's fence)."""
    out = set()
    for cell in layout.safe_cells:
        for dr, dc in MOVES:
            nxt = (cell[0] + dr, cell[1] + dc)
            if layout.in_grid(nxt) and not layout.is_safe(nxt):
                out.add((cell, nxt) if cell <= nxt else (nxt, cell))
    return frozenset(out)
