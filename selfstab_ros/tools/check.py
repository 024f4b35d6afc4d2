"""``selfstab check``: report the legitimate unsafe states a model cannot recover from (eq. 3)."""
from __future__ import annotations

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.recoverability import RecoverabilityReport, action_to_sigma, check_grid


def check_grid_model(model: SafetyModel, layout: str | None = None) -> RecoverabilityReport:
    """Check eq. 3 on a grid model, with the walls of the maze ``layout`` known in advance.

    ``layout`` is a layout name (like ``"walls"``) or file; without it no walls are assumed.
    """
    blocked: list[tuple[tuple[int, ...], int]] = []
    if layout:
        from selfstab_ros.worlds.maze import load_layout
        maze = load_layout(layout)
        sigma_of = action_to_sigma(model)
        for cell in maze.cells:
            for action, sigma in sigma_of.items():
                if maze.blocked(cell, action):
                    blocked.append((cell, sigma))
    return check_grid(model, blocked)
