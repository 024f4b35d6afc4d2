"""The recoverability condition (paper eq. 3) made checkable before deployment.

For a continuous model (``check_continuous``): sampled legitimate unsafe states, the configured
strategy simulated on a one-step model learned from the data; see the section below.

For a grid model: every legitimate unsafe state must reach a safe visited state through moves
that Omega knows some action induces. The check builds the same distance-to-safety field the
``field`` strategy uses (multi-source BFS from Psi inside L), optionally with walls known in
advance, and lists the legitimate unsafe states from which no path exists.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, CellSet, Region
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig
from selfstab_ros.core.strategies import FieldStrategy

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class RecoverabilityReport:
    """What the check found.

    Attributes:
        unsafe_states: number of legitimate states where Z fails.
        recoverable: how many of them reach a safe visited state.
        unrecoverable: those that do not, sorted.
        max_steps: the longest shortest recovery among the recoverable ones.
        mean_steps: the mean shortest recovery.
        moves: per move of Sigma that Omega knows: (label, best action, P(sigma | action)).

    """

    unsafe_states: int
    recoverable: int
    unrecoverable: tuple[tuple[int, ...], ...]
    max_steps: int
    mean_steps: float
    moves: tuple[tuple[str, str, float], ...]

    @property
    def holds(self) -> bool:
        """Whether the recoverability condition holds: every unsafe state recovers."""
        return not self.unrecoverable

    def to_text(self, limit: int = 20) -> str:
        """Return a human-readable summary (at most ``limit`` unrecoverable states listed)."""
        lines = ['moves Omega can induce:']
        lines += [f'  {label}: action {action} with P = {p:.3f}'
                  for label, action, p in self.moves]
        lines.append(f'legitimate unsafe states: {self.unsafe_states}; recoverable: '
                     f'{self.recoverable}; unrecoverable: {len(self.unrecoverable)}')
        if self.recoverable:
            lines.append(f'shortest recovery: mean {self.mean_steps:.2f} steps, '
                         f'max {self.max_steps} steps')
        if self.unrecoverable:
            shown = ', '.join(str(c) for c in self.unrecoverable[:limit])
            more = len(self.unrecoverable) - limit
            lines.append(f'unrecoverable: {shown}' + (f' and {more} more' if more > 0 else ''))
        lines.append('recoverability condition (paper eq. 3): ' +
                     ('HOLDS' if self.holds else 'FAILS'))
        return '\n'.join(lines)


def check_grid(model: SafetyModel,
               blocked: Iterable[tuple[tuple[int, ...], int]] = ()) -> RecoverabilityReport:
    """Check eq. (3) on a grid model; ``blocked`` lists known walls as (cell, sigma) pairs.

    Raises:
        ConfigError: the model is not a grid model with a bounded L.

    """
    strategy = FieldStrategy(model)
    for cell, sigma in blocked:
        strategy.block(np.asarray(cell, dtype=np.float64), sigma)
    field = strategy.field()
    inside = strategy.inside
    origin = strategy.origin
    cells = np.argwhere(inside) + origin
    safe = model.safe.contains_many(cells.astype(np.float64))
    unsafe_cells = cells[~safe]
    values = field[tuple((unsafe_cells - origin).T)] if len(unsafe_cells) else np.zeros(0)
    finite = np.isfinite(values)
    moves = []
    for j, label in enumerate(model.changes.labels):
        if not np.any(model.changes.vectors[j]):
            continue
        choice = model.omega.find_action(j)
        if choice is not None:
            moves.append((label, model.actions[choice.action], choice.probability))
    unrecoverable = tuple(sorted(tuple(int(v) for v in c) for c in unsafe_cells[~finite]))
    return RecoverabilityReport(
        unsafe_states=int(len(unsafe_cells)), recoverable=int(finite.sum()),
        unrecoverable=unrecoverable,
        max_steps=int(values[finite].max()) if finite.any() else 0,
        mean_steps=float(values[finite].mean()) if finite.any() else 0.0, moves=tuple(moves))


def action_to_sigma(model: SafetyModel) -> dict[int, int]:
    """Map each action to the state change it most often produces (its move), from Omega."""
    out: dict[int, int] = {}
    probs = model.omega.probabilities()
    for a in range(len(model.actions)):
        if model.omega.transitions[a] == 0:
            continue
        out[a] = int(np.argmax(probs[a]))
    if not out:
        raise ConfigError('Omega is empty: the model has learned no action yet')
    return out


# --- continuous models -------------------------------------------------------------------------
#
# A continuous state space has no finite graph to search, so eq. (3) is checked on samples: draw
# legitimate unsafe states, run the configured strategy (the same Stabilizer the node runs) on
# a one-step predictor learned from the data, and count the samples that reach Z. What is
# checked is "the strategy recovers on what the model learned", a necessary condition for the
# robot: a sample that fails here will fail on the robot if the robot behaves as logged.


class Predictor(Protocol):
    """A learned one-step model: the next state of each (state, action) row."""

    name: str

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return the predicted next states, shape (n, dim)."""
        ...


class OmegaMeanPredictor:
    """``s + mean Delta(a)``: Omega's global mean change per action (the same everywhere)."""

    name = 'omega'

    def __init__(self, model: SafetyModel) -> None:
        """Read the per-action mean changes; an action never seen changes nothing."""
        means = np.zeros((len(model.actions), model.dim))
        for a in range(len(model.actions)):
            mean = model.omega.mean_change(a)
            if mean is not None:
                means[a] = mean
        self._means = means

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return ``states + mean change of each action``."""
        out: FloatArray = np.asarray(states, dtype=np.float64) + self._means[actions]
        return out


class NearestTransitionPredictor:
    """``s + (s2 - s1)`` of the nearest recorded transition (s1, a, s2) under the same action.

    The change is taken from where the robot really was, so it follows state-dependent effects
    that Omega's global mean averages away.
    """

    name = 'nearest'

    def __init__(self, states: FloatArray, actions: IntArray, next_states: FloatArray,
                 metric: Metric, n_actions: int) -> None:
        """Index the recorded transitions per action (KD-tree under the metric's weights)."""
        s = np.asarray(states, dtype=np.float64)
        a = np.asarray(actions, dtype=np.int64)
        d = np.asarray(next_states, dtype=np.float64) - s
        if s.ndim != 2 or len(s) == 0:
            raise ConfigError('no recorded transitions to predict from')
        self.metric = metric
        self._trees: list[Any] = []
        self._deltas: list[FloatArray] = []
        for action in range(n_actions):
            mask = a == action
            self._trees.append(cKDTree(metric.scale(s[mask])) if mask.any() else None)
            self._deltas.append(d[mask])

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return each state plus the change of its nearest same-action transition."""
        s = np.asarray(states, dtype=np.float64)
        out = s.copy()
        for action in np.unique(actions):
            tree = self._trees[int(action)]
            if tree is None:
                continue  # never recorded: predicted to change nothing
            rows = np.flatnonzero(actions == action)
            _, index = tree.query(self.metric.scale(s[rows]), p=self.metric.p)
            out[rows] = s[rows] + self._deltas[int(action)][index]
        return out


@dataclass(frozen=True)
class SampleOutcome:
    """What one simulated recovery did."""

    start: tuple[float, ...]
    recovered: bool
    steps: int
    reason: str


@dataclass(frozen=True)
class ContinuousReport:
    """What the sampled check found.

    Attributes:
        predictor: the one-step model used (``omega``, ``nearest`` or ``local``).
        strategy: the recovery strategy simulated.
        samples: legitimate unsafe states drawn.
        recovered: how many reached Z within ``max_steps``.
        mean_steps, max_steps: recovery time of the recovered samples.
        failures: failure reason -> count.
        regions: per region (where each attribute lies against Z: below, in, above), the
            samples drawn and recovered, worst first.
        examples: a few failed starts.
        sampled_box: the box the samples were drawn from (L, with unbounded sides cut to the
            data's range).

    """

    predictor: str
    strategy: str
    samples: int
    recovered: int
    mean_steps: float
    max_steps: int
    failures: dict[str, int]
    regions: tuple[tuple[str, int, int], ...]
    examples: tuple[SampleOutcome, ...]
    sampled_box: tuple[tuple[float, ...], tuple[float, ...]]

    @property
    def share(self) -> float:
        """The share of samples recovered (1.0 for no sample)."""
        return self.recovered / self.samples if self.samples else 1.0

    @property
    def holds(self) -> bool:
        """Whether every sample recovered: eq. (3) holds on the samples under the model."""
        return self.recovered == self.samples

    def to_text(self, limit: int = 5) -> str:
        """Return a human-readable summary."""
        low, high = self.sampled_box
        lines = [f'sampled {self.samples} legitimate unsafe states in the box '
                 f'{[round(v, 4) for v in low]} .. {[round(v, 4) for v in high]}',
                 f'simulated strategy {self.strategy!r} on the learned one-step model '
                 f'{self.predictor!r}',
                 f'recovered: {self.recovered} of {self.samples} ({100 * self.share:.1f}%)']
        if self.recovered:
            lines.append(f'recovery time: mean {self.mean_steps:.1f} steps, max '
                         f'{self.max_steps} steps')
        for reason, n in sorted(self.failures.items(), key=lambda kv: -kv[1]):
            lines.append(f'  not recovered ({reason}): {n}')
        failing = [r for r in self.regions if r[2] < r[1]]
        if failing:
            lines.append('worst regions (where each attribute lies against Z):')
            for label, n, ok in failing[:limit]:
                lines.append(f'  {label}: {ok} of {n} recovered ({100 * ok / n:.0f}%)')
        for ex in self.examples[:limit]:
            lines.append(f'  e.g. from {[round(v, 4) for v in ex.start]}: {ex.reason} after '
                         f'{ex.steps} steps')
        lines.append('recoverability condition (paper eq. 3) on these samples: '
                     + ('HOLDS' if self.holds else 'FAILS'))
        return '\n'.join(lines)


def _region_label(state: FloatArray, safe: Region, names: Sequence[str]) -> str:
    if not isinstance(safe, Box):
        return 'all'
    parts = []
    for i, name in enumerate(names):
        if state[i] < safe.low[i]:
            parts.append(f'{name} below Z')
        elif state[i] > safe.high[i]:
            parts.append(f'{name} above Z')
    return ', '.join(parts) or 'inside Z bounds'


def sampling_box(model: SafetyModel, data: FloatArray | None = None,
                 margin: float = 0.5) -> tuple[FloatArray, FloatArray]:
    """Return the box legitimate states are drawn from.

    L's finite bounds; an unbounded side is cut at the range of ``data`` (recorded states, Psi)
    widened by ``margin`` times that range.

    Raises:
        ConfigError: when L is not a box and no data bounds it.

    """
    if isinstance(model.legitimate, Box):
        low = np.asarray(model.legitimate.low, dtype=np.float64)
        high = np.asarray(model.legitimate.high, dtype=np.float64)
    elif isinstance(model.legitimate, CellSet):
        low, high = model.legitimate.array.min(axis=0), model.legitimate.array.max(axis=0)
    else:
        raise ConfigError('the continuous check samples box regions only')
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        if data is None or len(data) == 0:
            raise ConfigError('L is unbounded and the model holds no states to bound the '
                              'samples with')
        d_low, d_high = data.min(axis=0), data.max(axis=0)
        pad = margin * np.maximum(d_high - d_low, 1e-9)
        low = np.where(np.isfinite(low), low, d_low - pad)
        high = np.where(np.isfinite(high), high, d_high + pad)
    return low, high


def check_continuous(model: SafetyModel, predictor: Predictor, config: StabilizerConfig,
                     *, samples: int = 500, max_steps: int = 200, seed: int = 0,
                     data: FloatArray | None = None) -> ContinuousReport:
    """Check eq. (3) on ``samples`` legitimate unsafe states under a learned predictor.

    Each sample runs the Stabilizer (configured strategy, nudge period, hysteresis) from that
    state; a NUDGE advances the state by ``predictor`` under the chosen action, a HOLD leaves
    it where it is (the hold command), a STOP ends the sample unrecovered, and so does leaving
    L or ``max_steps`` steps without Z.

    Raises:
        ConfigError: no legitimate unsafe state could be drawn, or bad arguments.

    """
    if samples <= 0 or max_steps <= 0:
        raise ConfigError(f'samples and max_steps must be > 0, got {samples}, {max_steps}')
    if len(model.safe_visited()) == 0:
        raise ConfigError('the model has no safe visited state (Psi): nothing to recover to; '
                          'learn from logs first')
    low, high = sampling_box(model, data if data is not None else model.visited.states)
    rng = np.random.default_rng(seed)
    starts = np.empty((0, model.dim))
    for _ in range(1000):
        draw = rng.uniform(low, high, size=(max(4 * samples, 64), model.dim))
        keep = model.legitimate.contains_many(draw) & ~model.safe.contains_many(draw)
        starts = np.concatenate([starts, draw[keep]])[:samples]
        if len(starts) >= samples:
            break
    if len(starts) == 0:
        raise ConfigError('no legitimate unsafe state in the sampled box: Z covers L')
    stabilizer = Stabilizer(model, config)
    outcomes: list[SampleOutcome] = []
    for start in starts:
        outcomes.append(simulate_recovery(stabilizer, predictor, start, max_steps))
    regions: dict[str, list[int]] = {}
    for out in outcomes:
        label = _region_label(np.asarray(out.start), model.safe, model.state_names)
        entry = regions.setdefault(label, [0, 0])
        entry[0] += 1
        entry[1] += int(out.recovered)
    ordered = sorted(((k, v[0], v[1]) for k, v in regions.items()),
                     key=lambda r: (r[2] / r[1], -r[1], r[0]))
    ok = [o for o in outcomes if o.recovered]
    failures: dict[str, int] = {}
    for o in outcomes:
        if not o.recovered:
            failures[o.reason] = failures.get(o.reason, 0) + 1
    return ContinuousReport(
        predictor=predictor.name, strategy=config.strategy, samples=len(outcomes),
        recovered=len(ok), mean_steps=float(np.mean([o.steps for o in ok])) if ok else 0.0,
        max_steps=max((o.steps for o in ok), default=0), failures=failures,
        regions=tuple(ordered), examples=tuple(o for o in outcomes if not o.recovered)[:10],
        sampled_box=(tuple(float(v) for v in low), tuple(float(v) for v in high)))


def simulate_recovery(stabilizer: Stabilizer, predictor: Predictor, start: FloatArray,
                      max_steps: int = 200) -> SampleOutcome:
    """Run one recovery from ``start`` on the predictor (see :func:`check_continuous`)."""
    stabilizer.reset()
    s = start.copy()
    begin = tuple(float(v) for v in start)
    for step in range(max_steps + 1):
        decision = stabilizer.step(s)
        if decision.mode is Mode.SAFE:
            return SampleOutcome(begin, True, step, '')
        if decision.mode is Mode.STOP:
            reason = 'left L' if not decision.legitimate else decision.reason or 'stop'
            return SampleOutcome(begin, False, step, reason)
        if decision.mode is Mode.NUDGE and decision.action is not None:
            s = predictor.predict(s[None, :], np.asarray([decision.action]))[0]
            if not np.all(np.isfinite(s)):
                return SampleOutcome(begin, False, step, 'the model predicted a non-finite '
                                     'state')
    return SampleOutcome(begin, False, max_steps, f'no Z within {max_steps} steps')
