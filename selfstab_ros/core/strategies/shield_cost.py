"""What a good recovery of a flying robot is: the shield's rollout cost and the learned ground.

:class:`RecoveryCost` scores closed-loop rollouts (:class:`~.lqr.Rollouts`) at their block
ends: reaching Z calm (slow sideways, upright, not falling fast) and cheap in fuel is good;
touching down outside Z is a failure (a soft touchdown less bad than a crash), and so are
flipping over and leaving the episode's lateral range; a rollout that neither reaches Z nor
fails costs its distance to Z at the end. The attribute roles (horizontal and vertical
position and velocity, tilt) are :class:`Roles`.

:class:`GroundMap` is the ground a touchdown is judged against, learned from the recorded
states' contact flags: per bin of horizontal distance from the origin, the highest vertical
position at which a contact was recorded (terrain drawn anew each episode: the envelope over
many is what a plan must clear), non-decreasing outward, and beyond the last recorded contact
the last height plus ``unknown_margin`` per bin.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: The cost of a rollout that fails (touchdown outside Z, flip, leaving the lateral range).
FAIL = 1000.0
#: The cost of a rollout that neither reaches Z nor fails within the horizon, before distance.
OPEN = 300.0


@dataclass(frozen=True)
class Roles:
    """Which attribute indices the cost reads: x, y (vertical), vx, vy, tilt."""

    x: int
    y: int
    vx: int
    vy: int
    tilt: int


@dataclass(frozen=True)
class CostConfig:
    """The rollout cost's weights, in the state's units (a lander's observation).

    Attributes:
        entry_margin: Z counts as reached this deep inside its bounds.
        y_dead: outside Z, a block end this close to the ground is a touchdown.
        y_floor: outside Z, each block end lower than this over the ground costs
            ``w_floor`` per unit.
        x_dead: |x| beyond this fails (the lander's episode ends at 1).
        tilt_dead: |tilt| beyond this fails (a flip).
        tilt_soft: |tilt| beyond this costs ``w_tilt`` per unit per block end.
        w_fuel: per unit of fuel until Z is reached.
        w_entry_vx, w_entry_tilt, w_entry_vy: at entry into Z: |vx|, |tilt| and falling
            faster than ``entry_vy``.
        w_open: per unit of distance to Z at the end of a rollout that neither reached Z
            nor failed.
        w_unknown: per block end where the model has no support.
        soft_vy, soft_tilt, soft_bonus, w_impact: a touchdown outside Z slower than
            ``soft_vy`` and less tilted than ``soft_tilt`` costs ``soft_bonus`` less than a
            failure; each unit beyond them costs ``w_impact``.

    """

    entry_margin: float = 0.02
    y_dead: float = 0.02
    y_floor: float = 0.12
    x_dead: float = 0.95
    tilt_dead: float = 1.2
    tilt_soft: float = 0.4
    w_floor: float = 100.0
    w_tilt: float = 50.0
    w_fuel: float = 0.3
    w_entry_vx: float = 30.0
    w_entry_tilt: float = 30.0
    w_entry_vy: float = 100.0
    entry_vy: float = -0.3
    w_open: float = 500.0
    w_unknown: float = 5.0
    soft_vy: float = 0.15
    soft_tilt: float = 0.3
    soft_bonus: float = 400.0
    w_impact: float = 2000.0


def z_bounds(model: SafetyModel) -> tuple[FloatArray, FloatArray]:
    """Return Z's box bounds where they are stricter than L's (elsewhere -inf, inf).

    Raises:
        ConfigError: Z is no box.

    """
    safe, legit = model.safe, model.legitimate
    if not isinstance(safe, Box):
        raise ConfigError('the shield needs a box Z')
    low = np.asarray(safe.low, dtype=np.float64).copy()
    high = np.asarray(safe.high, dtype=np.float64).copy()
    if isinstance(legit, Box):
        same = (low <= np.asarray(legit.low)) & (high >= np.asarray(legit.high))
        low[same], high[same] = -np.inf, np.inf
    return low, high


class GroundMap:
    """The highest recorded contact height per bin of |x| (see the module docstring).

    Args:
        states: recorded states.
        x, y: the horizontal and vertical attribute indices.
        contacts: the contact-flag attribute indices (> 0.5: in contact).
        width: bin width; reach: the farthest |x| binned.

    """

    def __init__(self, states: FloatArray, x: int, y: int, contacts: IntArray, *,
                 width: float = 0.1, reach: float = 1.0, unknown_margin: float = 0.1) -> None:
        """Learn the envelope from the recorded states."""
        s = np.asarray(states, dtype=np.float64)
        touching = np.any(s[:, contacts] > 0.5, axis=1) if len(contacts) else np.zeros(
            len(s), dtype=np.bool_)
        ax, height = np.abs(s[touching, x]), s[touching, y]
        edges = np.arange(0.0, reach + 1e-9, width)
        heights, last = [], 0.0
        for low in edges[:-1]:
            m = (ax >= low) & (ax < low + width)
            last = max(last, float(height[m].max())) if m.any() else last + unknown_margin
            heights.append(last)
        self.centers = edges[:-1] + width / 2
        self.heights = np.asarray(heights)

    def height(self, x: FloatArray) -> FloatArray:
        """Return the ground envelope under each x."""
        out: FloatArray = np.interp(np.abs(x), self.centers, self.heights)
        return out


class RecoveryCost:
    """Scores rollouts at their block ends (see the module docstring).

    After a call, ``ok`` says per rollout whether it reached Z before failing and ``failed``
    whether it failed first.
    """

    def __init__(self, config: CostConfig, low: FloatArray, high: FloatArray, roles: Roles,
                 ground: GroundMap | None = None) -> None:
        """Prepare Z's finite bounds."""
        self.c = config
        self.roles = roles
        dims = [i for i in range(len(low)) if np.isfinite(low[i]) or np.isfinite(high[i])]
        if not dims:
            raise ConfigError('the shield needs a Z that bounds some attribute more than L')
        self.dims = np.asarray(dims, dtype=np.int64)
        self.low, self.high = low[self.dims], high[self.dims]
        self.ground = ground
        self.ok: BoolArray = np.zeros(0, dtype=np.bool_)
        self.failed: BoolArray = np.zeros(0, dtype=np.bool_)

    def distance(self, states: FloatArray) -> FloatArray:
        """Return d_Z (the summed excess over Z's finite bounds) of rows (..., dim)."""
        v = states[..., self.dims]
        out: FloatArray = (np.maximum(self.low - v, 0.0)
                           + np.maximum(v - self.high, 0.0)).sum(-1)
        return out

    def __call__(self, pts: FloatArray, fuel: FloatArray, known: BoolArray) -> FloatArray:
        """Return one cost per rollout from its block ends.

        ``pts`` (n, B, dim) the block-end states, ``fuel`` (n, B) the cumulative fuel,
        ``known`` (n, B) whether the model has support at each block end.
        """
        c, r = self.c, self.roles
        n, blocks = pts.shape[:2]
        rows = np.arange(n)
        d_z = self.distance(pts)
        v = pts[..., self.dims]
        inside = np.all((v >= self.low + c.entry_margin) & (v <= self.high - c.entry_margin),
                        -1)
        x, tilt = pts[..., r.x], pts[..., r.tilt]
        y = pts[..., r.y] if self.ground is None else pts[..., r.y] - self.ground.height(x)
        dead = (((y < c.y_dead) & ~inside) | (np.abs(x) > c.x_dead)
                | (np.abs(tilt) > c.tilt_dead))
        big = blocks + 1
        first_in = np.where(inside.any(1), inside.argmax(1), big)
        first_dead = np.where(dead.any(1), dead.argmax(1), big)
        stop = np.minimum(np.minimum(first_in, first_dead), blocks - 1)
        alive = np.arange(blocks)[None, :] <= stop[:, None]
        soft = (c.w_tilt * np.maximum(np.abs(tilt) - c.tilt_soft, 0.0)
                + c.w_floor * np.maximum(c.y_floor - y, 0.0) * ~inside
                + c.w_unknown * ~known)
        cost = (soft * alive).sum(1) + c.w_fuel * fuel[rows, stop]
        ok = first_in < first_dead
        failed = first_dead < first_in
        at = pts[rows, np.minimum(first_in, blocks - 1)]
        entry = (c.w_entry_vx * np.abs(at[:, r.vx]) + c.w_entry_tilt * np.abs(at[:, r.tilt])
                 + c.w_entry_vy * np.maximum(c.entry_vy - at[:, r.vy], 0.0))
        cost += np.where(ok, entry, 0.0)
        end = np.minimum(first_dead, blocks - 1)
        at_dead = pts[rows, end]
        impact = (np.maximum(-at_dead[:, r.vy] - c.soft_vy, 0.0)
                  + np.maximum(np.abs(at_dead[:, r.tilt]) - c.soft_tilt, 0.0))
        touchdown = y[rows, end] < c.y_dead
        # a touchdown outside Z: a soft one (slow, upright) lands outside, better than a
        # crash, so when no rollout reaches Z the cheapest brakes instead of giving up
        fail = np.where(touchdown, FAIL - c.soft_bonus + c.w_impact * impact, FAIL)
        cost += np.where(failed, fail + 100.0 * d_z[rows, end] - 2.0 * first_dead, 0.0)
        cost += np.where(~ok & ~failed, OPEN + c.w_open * d_z[:, -1], 0.0)
        self.ok, self.failed = ok, failed
        return cost
