"""``selfstab check``: report the legitimate unsafe states a model cannot recover from (eq. 3).

For a grid model, a search over the grid (some action sequence reaches Z) and, given the
node's params file or ``-p`` overrides, the node's own decision rule run from every legitimate
unsafe cell on the model's moves with the walls of a known layout: what the configured
strategy really does (greedy stalls at a wall the search routes around).
"""
from __future__ import annotations

import os
from typing import Any

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.recoverability import (
    GridPredictor,
    RecoverabilityReport,
    action_to_sigma,
    check_grid,
    legitimate_unsafe_cells,
)
from selfstab_ros.core.recoverability_continuous import (
    CommandActions,
    ContinuousReport,
    check_continuous,
)


def _walls(model: SafetyModel, layout: str | None) -> tuple[list[tuple[tuple[int, ...], int]],
                                                            list[tuple[tuple[int, ...], int]]]:
    """The layout's walls as (cell, sigma) and as (cell, action) pairs."""
    by_sigma: list[tuple[tuple[int, ...], int]] = []
    by_action: list[tuple[tuple[int, ...], int]] = []
    if layout:
        from selfstab_ros.worlds.maze import load_layout
        maze = load_layout(layout)
        sigma_of = action_to_sigma(model)
        for cell in maze.cells:
            for action, sigma in sigma_of.items():
                if maze.blocked(cell, action):
                    by_sigma.append((cell, sigma))
                    by_action.append((cell, action))
    return by_sigma, by_action


def check_grid_model(model: SafetyModel, layout: str | None = None) -> RecoverabilityReport:
    """Check eq. 3 on a grid model, with the walls of the maze ``layout`` known in advance.

    ``layout`` is a layout name (like ``"walls"``) or file; without it no walls are assumed.
    """
    return check_grid(model, _walls(model, layout)[0])


def simulate_grid_model(model: SafetyModel, layout: str | None = None, *,
                        params_file: str | os.PathLike[str] | None = None,
                        overrides: dict[str, Any] | None = None,
                        max_steps: int = 200) -> ContinuousReport:
    """Run the node's decision rule (params file, ``-p``) from every legitimate unsafe cell.

    Each cell's recovery steps the model's moves (Omega's most likely change of each action)
    with the ``layout``'s walls; the field strategy learns a wall by bumping into it as on the
    robot. The report counts the cells that reach Z within ``max_steps``.
    """
    from selfstab_ros.tools.check_continuous import ArbiterController, supervision_for
    supervision = supervision_for(model, params_file, overrides)
    controller = ArbiterController(supervision)
    prepared = supervision.model
    predictor = GridPredictor(prepared, _walls(prepared, layout)[1])
    return check_continuous(prepared, predictor, controller, max_steps=max_steps,
                            commands=CommandActions(supervision.stop_action,
                                                    supervision.hold_action),
                            strategy=controller.strategy,
                            starts=legitimate_unsafe_cells(prepared))
