"""The nominal lander policy until a trained one ships: Gymnasium's heuristic, ported.

A port of ``gymnasium.envs.box2d.lunar_lander.heuristic`` (discrete branch) that works on the
8-tuple state alone: it tilts towards the pad in proportion to the horizontal offset and speed
(at most 0.4 rad), holds a hover height proportional to the horizontal offset, and after
touchdown only brakes the fall. The gains are Gymnasium's; ``HeuristicGains`` exposes them so an
adaptation to the PyBullet lander (rigid legs, flat ground) is a parameter, not a fork.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from selfstab_ros.core.validation import as_state
from selfstab_ros.worlds.lander_model import LEFT, MAIN, NOOP, RIGHT


@dataclass(frozen=True)
class HeuristicGains:
    """Gains of the heuristic (defaults: Gymnasium's).

    Attributes:
        angle_per_x: target tilt per unit of horizontal offset.
        angle_per_vx: target tilt per unit of horizontal speed.
        max_angle: limit of the target tilt (rad).
        hover_per_x: target height per unit of horizontal offset.
        angle_p, angle_d: tilt error and turn-rate gains.
        hover_p, hover_d: height error and vertical speed gains.
        dead_band: smallest command that fires an engine.

    """

    angle_per_x: float = 0.5
    angle_per_vx: float = 1.0
    max_angle: float = 0.4
    hover_per_x: float = 0.55
    angle_p: float = 0.5
    angle_d: float = 1.0
    hover_p: float = 0.5
    hover_d: float = 0.5
    dead_band: float = 0.05


def heuristic_action(state: Any, gains: HeuristicGains | None = None) -> int:
    """Return the heuristic's action (0 noop, 1 left, 2 main, 3 right) for an 8-tuple state.

    Raises:
        InvalidInputError: for a malformed state.

    """
    g = gains or HeuristicGains()
    s = as_state(state, 8)
    angle_targ = float(np.clip(s[0] * g.angle_per_x + s[2] * g.angle_per_vx,
                               -g.max_angle, g.max_angle))
    hover_targ = g.hover_per_x * abs(s[0])
    angle_todo = (angle_targ - s[4]) * g.angle_p - s[5] * g.angle_d
    hover_todo = (hover_targ - s[1]) * g.hover_p - s[3] * g.hover_d
    if s[6] or s[7]:
        angle_todo = 0.0
        hover_todo = -s[3] * g.hover_d
    if hover_todo > abs(angle_todo) and hover_todo > g.dead_band:
        return MAIN
    if angle_todo < -g.dead_band:
        return RIGHT
    if angle_todo > g.dead_band:
        return LEFT
    return NOOP


class HeuristicLanderPolicy:
    """The heuristic as a policy object: ``action(state) -> int``."""

    def __init__(self, gains: HeuristicGains | None = None) -> None:
        """Use the given gains (Gymnasium's by default)."""
        self.gains = gains or HeuristicGains()

    def action(self, state: Any) -> int:
        """Return the action for a state."""
        return heuristic_action(state, self.gains)
