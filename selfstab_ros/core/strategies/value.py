"""``value``: recovery by a value function, steps to Z computed ahead on the learned dynamics.

:class:`ValueGrid` computes V(s), the control steps from s into Z, on a grid over the whole
state by value iteration under the model's :class:`~selfstab_ros.core.dynamics.LearnedDynamics`.
A *macro step* holds one action for ``hold`` control steps: one that enters Z after j steps
costs j; one that leaves L, or steps where the model does not know the action's effect (no
recorded transition near: unknown), is forbidden. Where a macro step ends, V is read by
multilinear interpolation over the grid (an angle's axis wraps), over the corners that have a
known way on (*live* corners) while they carry at least half the weight; else the end costs
:data:`UNKNOWN_END` steps, so recoveries that end where the model knows nothing are avoided.

Declared invariances keep it cheap: attributes the dynamics do not depend on (a base's x, y;
``dynamics.depends_on``) only translate, so each macro step is rolled out once per grid
combination of the others and shifted to every position. "Turn to face Z, then drive" falls
out of V; nothing about turning is built in.

:class:`ValueStrategy` rolls each action out ``lookahead`` steps from the current state on the
same dynamics and takes the one of least (steps + V at the end); an action whose rollout is
unknown or leaves L is not taken, and with none left it returns None: the stabilizer stops the
robot (its stop command), and the next decision starts again from where the robot is then.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any
from weakref import WeakKeyDictionary

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import LearnedDynamics, wrap
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.strategies.base import Nudge
from selfstab_ros.core.strategies.geometry import nudge_for
from selfstab_ros.core.transitions import TransitionStore

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: V of a node from which no known, legitimate way into Z was found.
UNREACHABLE = 1e6
#: What a macro step's end costs (steps) when less than LIVE_SHARE of its interpolation
#: weight lies on live nodes.
UNKNOWN_END = 500.0
LIVE_SHARE = 0.5
#: The largest grid (nodes) a value grid may have.
MAX_NODES = 2_000_000
#: Online learning: the grid is rebuilt (seconds) once the store grew by this factor.
REBUILD_GROWTH = 1.25
#: Cells per attribute when none are configured: bounded, angle, other.
DEFAULT_CELLS = (25, 24, 3)
_CHUNK = 1 << 18


@dataclass(frozen=True)
class GridAxis:
    """The grid along one attribute: ``cells`` nodes from ``low`` to ``high``.

    ``low``/``high`` None: L's bounds where finite, [-pi, pi) for an angle, else the recorded
    range. Written ``'name:cells'`` or ``'name:low:high:cells'`` (``value.grid`` entries).
    """

    attribute: str
    cells: int
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.cells, bool) or int(self.cells) != self.cells or self.cells < 1:
            raise ConfigError(f'value grid {self.attribute!r}: cells must be an integer >= 1, '
                              f'got {self.cells!r}')
        if (self.low is None) != (self.high is None) or (
                self.low is not None and self.high is not None and not (
                    math.isfinite(self.low) and math.isfinite(self.high)
                    and self.low <= self.high)):
            raise ConfigError(f'value grid {self.attribute!r}: give both low and high, finite, '
                              f'low <= high (got {self.low}, {self.high})')

    @classmethod
    def parse(cls, text: str) -> GridAxis:
        """Read ``'name:cells'`` or ``'name:low:high:cells'``.

        Raises:
            ConfigError: for another shape or a value that is no number.

        """
        parts = [p.strip() for p in str(text).split(':')]
        try:
            if len(parts) == 2 and parts[0]:
                return cls(parts[0], _integer(parts[1]))
            if len(parts) == 4 and parts[0]:
                return cls(parts[0], _integer(parts[3]), float(parts[1]), float(parts[2]))
        except ValueError:
            pass
        raise ConfigError(f'value.grid entry {text!r} is not name:cells or name:low:high:cells '
                          "(e.g. 'w:-1.0:1.0:3')")

    def to_text(self) -> str:
        """The entry as written in ``value.grid``."""
        if self.low is None:
            return f'{self.attribute}:{self.cells}'
        return f'{self.attribute}:{self.low:g}:{self.high:g}:{self.cells}'


def _integer(text: str) -> int:
    value = float(text)
    if not value.is_integer():
        raise ValueError(text)
    return int(value)


@dataclass(frozen=True)
class ValueConfig:
    """Parameters of :class:`ValueGrid` and :class:`ValueStrategy`.

    Attributes:
        grid: the grid along named attributes (an attribute named by index works too); the
            others get 25 nodes across L where L bounds them, 24 around an angle, 3 across
            the recorded range otherwise.
        hold: control steps per macro step of the value iteration.
        lookahead: control steps each action is rolled out at a decision (0: ``hold``).
        max_iterations, tolerance: of the value iteration.

    """

    grid: tuple[GridAxis, ...] = ()
    hold: int = 5
    lookahead: int = 0
    max_iterations: int = 300
    tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if self.hold < 1 or self.lookahead < 0 or self.max_iterations < 1:
            raise ConfigError(f'value hold and max_iterations must be >= 1 and lookahead >= 0, '
                              f'got {self.hold}, {self.max_iterations}, {self.lookahead}')
        axes = tuple(a if isinstance(a, GridAxis) else GridAxis.parse(a) for a in self.grid)
        object.__setattr__(self, 'grid', axes)

    def axes_for(self, model: SafetyModel) -> list[GridAxis]:
        """One :class:`GridAxis` per attribute of ``model`` (the defaults where none is given).

        Raises:
            ConfigError: an entry naming no attribute, or one attribute twice.

        """
        names = list(model.state_names)
        given: dict[int, GridAxis] = {}
        for axis in self.grid:
            name = axis.attribute
            index = names.index(name) if name in names else (
                int(name) if name.isdigit() and int(name) < len(names) else -1)
            if index < 0:
                raise ConfigError(f'value.grid entry {axis.to_text()!r}: {name!r} is neither '
                                  f'one of {names} nor an index 0..{len(names) - 1}')
            if index in given:
                raise ConfigError(f'value.grid names {names[index]!r} twice')
            given[index] = axis
        bounded, angle, other = DEFAULT_CELLS
        legit = model.legitimate
        low = np.asarray(getattr(legit, 'low', np.full(model.dim, -np.inf)), dtype=np.float64)
        high = np.asarray(getattr(legit, 'high', np.full(model.dim, np.inf)), dtype=np.float64)
        angles = model.angle_mask
        out = []
        for j, name in enumerate(names):
            if j in given:
                out.append(given[j])
                continue
            cells = angle if angles[j] else bounded if np.isfinite(low[j]) and np.isfinite(
                high[j]) else other
            out.append(GridAxis(name, cells))
        return out

    def cells_for(self, model: SafetyModel) -> tuple[int, ...]:
        """The grid's nodes per attribute of ``model``."""
        return tuple(a.cells for a in self.axes_for(model))


def grid_problem(model: SafetyModel, config: ValueConfig) -> str | None:
    """Why a value grid of ``config`` cannot serve ``model`` (too large, no box), or None."""
    if not isinstance(model.legitimate, Box) or not isinstance(model.safe, Box):
        return 'the value strategy needs L and Z as boxes'
    try:
        nodes = int(np.prod(config.cells_for(model), dtype=np.float64))
    except ConfigError as exc:
        return str(exc)
    if nodes > MAX_NODES:
        return (f'the value grid of {list(config.cells_for(model))} cells has {nodes} nodes; '
                f'at most {MAX_NODES} (set fewer cells in value.grid)')
    return None


@dataclass(frozen=True)
class Axis:
    """One grid axis: ``n`` nodes from ``low`` to ``high`` (periodic: ``high`` excluded)."""

    low: float
    high: float
    n: int
    periodic: bool = False

    @property
    def nodes(self) -> FloatArray:
        """The node coordinates."""
        if self.periodic:
            out: FloatArray = self.low + (self.high - self.low) * np.arange(self.n) / self.n
            return out
        if self.n == 1:
            return np.array([0.5 * (self.low + self.high)])
        return np.linspace(self.low, self.high, self.n)

    def locate(self, values: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
        """Return the two bracketing node indices and the weight of the upper one."""
        if self.n == 1 or self.high <= self.low:
            zero = np.zeros(values.shape, dtype=np.int64)
            return zero, zero, np.zeros(values.shape)
        if self.periodic:
            u = ((values - self.low) / ((self.high - self.low) / self.n)) % self.n
            i0 = np.floor(u).astype(np.int64) % self.n
            return i0, (i0 + 1) % self.n, u - np.floor(u)
        u = np.clip((values - self.low) / ((self.high - self.low) / (self.n - 1)), 0.0,
                    self.n - 1)
        i0 = np.minimum(np.floor(u).astype(np.int64), self.n - 2)
        return i0, i0 + 1, u - i0


def _product(axes: Sequence[NDArray[Any]]) -> NDArray[Any]:
    """Every combination of the axes' values, one row each (C order); one empty row for none."""
    if not axes:
        return np.zeros((1, 0))
    mesh = np.meshgrid(*axes, indexing='ij')
    out: NDArray[Any] = np.stack([m.reshape(-1) for m in mesh], axis=1)
    return out


class ValueGrid:
    """V(s): control steps into Z under the learned dynamics, by value iteration on a grid."""

    def __init__(self, model: SafetyModel, dynamics: LearnedDynamics,
                 config: ValueConfig) -> None:
        """Lay out the grid, roll every macro step out, iterate to convergence."""
        problem = grid_problem(model, config)
        if problem:
            raise ConfigError(problem)
        t0 = time.perf_counter()
        self.model, self.dynamics, self.config = model, dynamics, config
        self.version = dynamics.version
        self.axes = [self._axis(j, axis) for j, axis in enumerate(config.axes_for(model))]
        self.shape = tuple(ax.n for ax in self.axes)
        self.live: BoolArray = np.ones(int(np.prod(self.shape)), dtype=np.bool_)
        self.iterations = 0
        self.values = self._iterate(*self._macro_steps())
        self.build_seconds = time.perf_counter() - t0

    def _axis(self, j: int, axis: GridAxis) -> Axis:
        model, n = self.model, axis.cells
        if model.angle_mask[j]:
            return Axis(-math.pi, math.pi, n, periodic=True)
        if axis.low is not None and axis.high is not None:
            return Axis(axis.low, axis.high, n)
        legit = model.legitimate
        if not isinstance(legit, Box):
            raise ConfigError('the value strategy needs L as a box')
        low, high = float(legit.low[j]), float(legit.high[j])
        if not (math.isfinite(low) and math.isfinite(high)):
            low = float(self.dynamics.recorded_low[j])
            high = float(self.dynamics.recorded_high[j])
        return Axis(low, high, n)

    def inside(self, states: FloatArray, safe: bool) -> BoolArray:
        """Whether each state lies in Z (``safe``) or in L."""
        flat = states.reshape(-1, states.shape[-1])
        region = self.model.safe if safe else self.model.legitimate
        out: BoolArray = region.contains_many(flat).reshape(states.shape[:-1])
        return out

    def _macro_steps(self) -> tuple[FloatArray, BoolArray, BoolArray, FloatArray]:
        """Every (node, action) macro step: cost, entered Z, forbidden, end state."""
        dyn, hold = self.dynamics, self.config.hold
        dim = self.model.dim
        moves = dyn.spec.prediction_mask
        depends, translate = np.flatnonzero(moves), np.flatnonzero(~moves)
        n_actions = len(self.model.actions)
        grids = [ax.nodes for ax in self.axes]
        combo = _product([np.arange(self.shape[j]) for j in depends]).astype(np.int64)
        shift = _product([np.arange(self.shape[j]) for j in translate]).astype(np.int64)
        n_c, n_t = len(combo), len(shift)
        start = np.zeros((n_c, dim))
        for k, j in enumerate(depends):
            start[:, j] = grids[j][combo[:, k]]
        rows = np.repeat(start, n_actions, axis=0)
        acts = np.tile(np.arange(n_actions, dtype=np.int64), n_c)
        path = np.empty((hold, len(rows), dim))
        known = np.empty((hold, len(rows)), dtype=np.bool_)
        s, ok = rows, np.ones(len(rows), dtype=np.bool_)
        for step in range(hold):  # the translated attributes start at 0 and only add up
            q = dyn.query(s, acts)
            ok = ok & q.known
            s = q.next_states
            path[step], known[step] = s, ok
        offsets = np.zeros((n_t, dim))
        for k, j in enumerate(translate):
            offsets[:, j] = grids[j][shift[:, k]]
        angles = self.model.angle_mask
        wrap_shifted = bool(len(translate) and angles[translate].any())
        cost = np.full((n_t, len(rows)), float(hold))
        entered = np.zeros((n_t, len(rows)), dtype=np.bool_)
        forbidden = np.zeros((n_t, len(rows)), dtype=np.bool_)
        end = np.empty((n_t, len(rows), dim))
        for step in range(hold):
            full = path[step][None, :, :] + offsets[:, None, :]
            if wrap_shifted:
                full[..., angles] = wrap(full[..., angles])
            running = ~entered & ~forbidden
            unknown = running & ~known[step][None, :]
            into = running & ~unknown & self.inside(full, True)
            out = running & ~unknown & ~into & ~self.inside(full, False)
            cost[into] = step + 1
            entered |= into
            forbidden |= unknown | out
            end = np.where(running[..., None], full, end)
        node = np.zeros((n_t, n_c, dim), dtype=np.int64)
        for k, j in enumerate(translate):
            node[:, :, j] = shift[:, k][:, None]
        for k, j in enumerate(depends):
            node[:, :, j] = combo[:, k][None, :]
        self._node_flat: IntArray = np.asarray(
            np.ravel_multi_index(tuple(node.reshape(-1, dim).T), self.shape), dtype=np.int64)
        n_nodes = n_t * n_c
        return (cost.reshape(n_nodes, n_actions), entered.reshape(n_nodes, n_actions),
                forbidden.reshape(n_nodes, n_actions), end.reshape(n_nodes, n_actions, dim))

    def corners(self, states: FloatArray) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
        """Flat indices (n, 2^dim) and multilinear weights of each state's grid corners."""
        n = len(states)
        idx = np.zeros((n, 1), dtype=np.int64)
        weight = np.ones((n, 1))
        for j, ax in enumerate(self.axes):
            i0, i1, frac = ax.locate(states[:, j])
            stride = int(np.prod(self.shape[j + 1:]))
            idx = np.concatenate([idx + (i0 * stride)[:, None], idx + (i1 * stride)[:, None]],
                                 axis=1)
            weight = np.concatenate([weight * (1 - frac)[:, None], weight * frac[:, None]],
                                    axis=1)
        return idx.astype(np.int32), weight.astype(np.float32)

    def _iterate(self, cost: FloatArray, entered: BoolArray, forbidden: BoolArray,
                 end: FloatArray) -> FloatArray:
        """Value iteration; nodes in Z are 0, nodes with no known way stay UNREACHABLE."""
        n_nodes = int(np.prod(self.shape))
        flat = self._node_flat
        in_z = self.inside(self.node_states(), True)
        values = np.full(n_nodes, UNREACHABLE)
        values[in_z] = 0.0
        live = np.ones(n_nodes, dtype=np.bool_)
        live[flat] = in_z[flat] | ~forbidden.all(axis=1)
        self.live = live
        open_rows = ~entered & ~forbidden
        node_of, action_of = np.nonzero(open_rows)
        ends = end[node_of, action_of]
        parts = [self.corners(ends[i:i + _CHUNK]) for i in range(0, len(ends), _CHUNK)]
        ci = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, 1), np.int32)
        cw = np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, 1), np.float32)
        live_w = cw * live[ci]
        total = live_w.sum(axis=1)
        enough = total >= LIVE_SHARE
        live_w = live_w[enough] / total[enough][:, None]
        ci_enough = ci[enough]
        base = np.where(entered, cost, UNREACHABLE)
        open_cost = cost[node_of, action_of]
        update = ~in_z[flat]
        for it in range(self.config.max_iterations):
            looked = np.full(len(node_of), UNKNOWN_END)
            looked[enough] = (live_w * values[ci_enough]).sum(axis=1)
            q = base.copy()
            q[node_of, action_of] = np.minimum(open_cost + looked, UNREACHABLE)
            best = q.min(axis=1)
            new = values.copy()
            new[flat[update]] = best[update]
            change = float(np.abs(new - values).max(initial=0.0))
            values = new
            self.iterations = it + 1
            if change < self.config.tolerance:
                break
        return values

    def node_states(self) -> FloatArray:
        """The state of every grid node, in flat order (n_nodes, dim)."""
        out: FloatArray = _product([ax.nodes for ax in self.axes]).astype(np.float64)
        return out

    def value(self, states: FloatArray) -> FloatArray:
        """V at states, interpolated over live corners (see the module docstring)."""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        idx, w = self.corners(s)
        live_w = w * self.live[idx]
        total = live_w.sum(axis=1)
        out: FloatArray = np.full(len(s), UNKNOWN_END)
        ok = total >= LIVE_SHARE
        out[ok] = np.minimum((live_w[ok] * self.values[idx[ok]]).sum(axis=1) / total[ok],
                             UNREACHABLE)
        return out

    def reachable_share(self) -> float:
        """Share of the grid's nodes in L outside Z from which a known way into Z was found."""
        states = self.node_states()
        mask = self.inside(states, False) & ~self.inside(states, True)
        return float(np.mean(self.values[mask] < UNKNOWN_END)) if mask.any() else 1.0


#: Grids built, per transition store, keyed by what they depend on (a rebuild takes seconds).
_GRIDS: WeakKeyDictionary[TransitionStore, dict[tuple[Any, ...], ValueGrid]] = \
    WeakKeyDictionary()


def value_grid(model: SafetyModel, config: ValueConfig) -> ValueGrid:
    """The value grid of ``model`` under ``config``, built once per store version.

    Each stabilizer a supervision builds (the node's, the what-if's, the check's) shares it.
    """
    store = model.transitions
    key = (store.version, len(store), config, repr(model.safe.to_dict()),
           repr(model.legitimate.to_dict()), model.actions, repr(model.spec))
    cache = _GRIDS.setdefault(store, {})
    grid = cache.get(key)
    if grid is None:
        cache.clear()
        grid = ValueGrid(model, LearnedDynamics.for_model(model), config)
        cache[key] = grid
    return grid


class ValueStrategy:
    """Descend the value grid: the action of least (steps + V) after a short rollout.

    Args:
        model: the safety model (Z, L, Omega for the nudge's diagnostics, the transitions).
        config: the grid and decision parameters.

    """

    name = 'value'

    def __init__(self, model: SafetyModel, config: ValueConfig | None = None) -> None:
        """Build (or reuse) the value grid of the model's transitions."""
        self.model = model
        self.config = config or ValueConfig()
        self.grid = value_grid(model, self.config)
        self.lookahead = self.config.lookahead or self.config.hold
        self._stale = False
        self.decisions = 0
        self.unknown = 0

    @property
    def dynamics(self) -> LearnedDynamics:
        """The learned dynamics the grid and the rollouts predict with."""
        return self.grid.dynamics

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Rebuild the grid (seconds) once the model learned a quarter more, else nothing."""
        size, built = len(self.model.transitions), self.grid.dynamics.size
        if self._stale and (size > built * REBUILD_GROWTH or size < built):
            self.grid = value_grid(self.model, self.config)
            self._stale = False

    def refresh(self) -> None:
        """The model learned more: a recovery starts on a rebuilt grid once it grew enough."""
        self._stale = True

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """The value grid does not adapt within a recovery."""

    def scores(self, state: FloatArray) -> tuple[FloatArray, BoolArray]:
        """Per action: predicted steps into Z (rollout + V), and whether it is known."""
        n_actions = len(self.model.actions)
        s = np.repeat(np.asarray(state, dtype=np.float64)[None, :], n_actions, axis=0)
        acts = np.arange(n_actions, dtype=np.int64)
        score = np.full(n_actions, float(self.lookahead))
        known = np.ones(n_actions, dtype=np.bool_)
        done = np.zeros(n_actions, dtype=np.bool_)
        dyn, grid = self.grid.dynamics, self.grid
        for step in range(self.lookahead):
            q = dyn.query(s, acts)
            known &= q.known | done
            s = np.where(done[:, None], s, q.next_states)
            into = ~done & grid.inside(s, True)
            score[into] = step + 1
            out = ~done & ~into & ~grid.inside(s, False)
            known &= ~out
            done |= into | out
        rest = ~done
        if rest.any():
            score[rest] += grid.value(s[rest])
        score[~known] = UNREACHABLE
        return np.minimum(score, UNREACHABLE), known

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the nudge of fewest predicted steps into Z, or None when nothing is known."""
        self.decisions += 1
        score, known = self.scores(state)
        if not known.any() or float(score.min()) >= UNREACHABLE:
            self.unknown += 1
            return None
        return nudge_for(self.model, int(np.argmin(score)), np.asarray(state), target)
