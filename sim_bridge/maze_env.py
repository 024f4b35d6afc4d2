"""The maze as a ``gymnasium.Env``: a thin shell over the pure dynamics in ``worlds.maze``.

Observations are ``[row, col]`` (int64); after an episode ends by leaving the grid the
observation is the off-grid cell, so the observation space spans the grid widened by the
largest perturbation. ``info`` carries the outcome, the cell right after the move and the
perturbation of the step (or None). Same seed, same trajectory: all randomness (start cell,
perturbations) comes from ``self.np_random``.
"""
from __future__ import annotations

from typing import Any

from selfstab_ros.extras import gymnasium as gym

import numpy as np
from gymnasium import spaces

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.worlds.maze import (
    ACTIONS,
    Cell,
    MazeLayout,
    MazeParams,
    load_layout,
    start_state,
    step,
)


class MazeEnv(gym.Env[np.ndarray, int]):
    """The paper's 20 x 20 maze with perturbations; actions N, S, E, W = 0..3.

    Args:
        layout: a ``MazeLayout`` or the name/path of a layout file (``open``, ``walls``).
        params: step limit, perturbation model and rewards.
        render_mode: ``None`` or ``ansi`` (the layout art with the robot as ``R``).

    """

    metadata = {'render_modes': ['ansi'], 'render_fps': 4}

    def __init__(self, layout: MazeLayout | str = 'open', params: MazeParams | None = None,
                 render_mode: str | None = None) -> None:
        """Build the spaces for the layout."""
        self.layout = layout if isinstance(layout, MazeLayout) else load_layout(layout)
        self.params = params or MazeParams()
        if render_mode is not None and render_mode not in self.metadata['render_modes']:
            raise InvalidInputError(f'unknown render_mode {render_mode!r}; use None or "ansi"')
        self.render_mode = render_mode
        reach = self.params.perturb_max
        low = np.array([1 - reach, 1 - reach], dtype=np.int64)
        high = np.array([self.layout.rows + reach, self.layout.cols + reach], dtype=np.int64)
        self.observation_space = spaces.Box(low, high, shape=(2,), dtype=np.int64)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._cell: Cell = self.layout.goal
        self._t = 0

    def _obs(self) -> np.ndarray:
        return np.array(self._cell, dtype=np.int64)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at a uniformly drawn safe cell (``options['start']`` overrides)."""
        super().reset(seed=seed)
        start = (options or {}).get('start')
        if start is None:
            self._cell = start_state(self.layout, self.np_random)
        else:
            cell = (int(start[0]), int(start[1]))
            if not self.layout.in_grid(cell) or cell == self.layout.goal:
                raise InvalidInputError(f'start {start!r} must be a non-goal grid cell')
            self._cell = cell
        self._t = 0
        return self._obs(), {'outcome': None, 'perturbation': None}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the action, then maybe a perturbation."""
        if not self.action_space.contains(action):
            raise InvalidInputError(f'maze action {action!r} is not one of 0..3')
        result = step(self.layout, self.params, self._cell, int(action), self._t,
                      self.np_random)
        self._cell = result.state
        self._t += 1
        info = {'outcome': result.outcome, 'moved_to': result.moved_to,
                'perturbation': None if result.perturbation is None
                else result.perturbation._asdict()}
        return self._obs(), float(result.reward), result.terminated, result.truncated, info

    def render(self) -> str | None:
        """Return the layout art with the robot drawn as ``R`` (``ansi`` mode)."""
        if self.render_mode != 'ansi':
            return None
        lines = self.layout.to_text().splitlines()[1:]
        r, c = self._cell
        if self.layout.in_grid(self._cell):
            row = list(lines[2 * r - 1])
            row[2 * c - 1] = 'R'
            lines[2 * r - 1] = ''.join(row)
        return '\n'.join(lines) + '\n'
