"""The recoverability condition (paper eq. 3) checked on samples, for continuous models.

A continuous state space has no finite graph to search, so eq. 3 is checked on samples: draw
legitimate unsafe states (:func:`sample_starts`), run the supervisor's own decision rule from
each (a :class:`Controller`: the node's arbiter built from its params file, or a bare
:class:`~selfstab_ros.core.stabilizer.Stabilizer`) on a one-step model learned from the data
(a :class:`Predictor`), and count the samples that reach Z.

The check is meant to predict deployment, and it is never optimistic by construction:

* a step the model does not know (no recorded transition near the state for that action: the
  learned dynamics' support rule) ends the sample as **not recovered**, and the report says
  where data is missing, by action and attribute;
* nothing is clipped into the range of the recorded states;
* the stop and hold commands step the model under the action they equal (the learned effect
  of braking); when they equal no action, a step that publishes them is unknown too;
* starts cover L outside Z on the attributes L bounds, angles (``dynamics.angles``) uniformly
  in [-pi, pi), and the attributes L leaves unbounded (velocities) as recorded: each start
  takes them from a recorded state, as a robot pushed in its usual motion.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from selfstab_ros.core.dynamics import LearnedDynamics, wrap
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, CellSet, Region
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class Predictor(Protocol):
    """A learned one-step model: the next state of (state, action) rows, and where it knows.

    Action index ``n_actions`` is the recorded behaviour (whatever the recorded transitions
    near the state did): what a passed-through nominal command is predicted to do.
    """

    name: str

    def query(self, states: FloatArray, actions: IntArray) -> tuple[FloatArray, BoolArray]:
        """Return the predicted next states (n, dim) and whether each is known."""
        ...

    def describe(self, state: FloatArray, action: int) -> tuple[str, str]:
        """Where data is missing for an unknown row: (a coarse region, a sentence)."""
        ...


def _wrapped(model: SafetyModel, states: FloatArray) -> FloatArray:
    mask = model.angle_mask
    if mask.any():
        states = states.copy()
        states[:, mask] = wrap(states[:, mask])
    return states


class OmegaMeanPredictor:
    """``s + mean Delta(a)``: Omega's global mean change per action (the same everywhere).

    Known wherever the action was recorded at all: this model claims to know every state.
    """

    name = 'omega'

    def __init__(self, model: SafetyModel) -> None:
        """Read the per-action mean changes; the behaviour's is their transition-weighted mean."""
        n = len(model.actions)
        means = np.zeros((n + 1, model.dim))
        counts = model.omega.transitions.astype(np.float64)
        for a in range(n):
            mean = model.omega.mean_change(a)
            if mean is not None:
                means[a] = mean
        if counts.sum() > 0:
            means[n] = model.omega.delta_sum.sum(axis=0) / counts.sum()
        self.model = model
        self._means = means
        self._seen = np.append(counts > 0, counts.sum() > 0)

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return ``states + mean change of each action``."""
        return self.query(states, actions)[0]

    def query(self, states: FloatArray, actions: IntArray) -> tuple[FloatArray, BoolArray]:
        """The prediction; known where the action was ever recorded."""
        out = np.asarray(states, dtype=np.float64) + self._means[actions]
        known: BoolArray = self._seen[actions]
        return _wrapped(self.model, out), known

    def describe(self, state: FloatArray, action: int) -> tuple[str, str]:
        """Only a never-recorded action is unknown."""
        return 'action never recorded', 'the action was never recorded'


class NearestTransitionPredictor:
    """``s + (s2 - s1)`` of the nearest recorded transition (s1, a, s2) under the same action.

    The change is taken from where the robot really was, so it follows state-dependent effects
    that Omega's global mean averages away; known wherever the action was recorded.
    """

    name = 'nearest'

    def __init__(self, states: FloatArray, actions: IntArray, next_states: FloatArray,
                 metric: Metric, n_actions: int, angles: BoolArray | None = None) -> None:
        """Index the recorded transitions per action (KD-tree under the metric's weights)."""
        s = np.asarray(states, dtype=np.float64)
        a = np.asarray(actions, dtype=np.int64)
        d = np.asarray(next_states, dtype=np.float64) - s
        if s.ndim != 2 or len(s) == 0:
            raise ConfigError('no recorded transitions to predict from')
        self.angles = angles if angles is not None and angles.any() else None
        if self.angles is not None:
            d[:, self.angles] = wrap(d[:, self.angles])
        self.metric = metric
        self._trees: list[Any] = []
        self._deltas: list[FloatArray] = []
        for action in [*range(n_actions), None]:
            mask = np.ones(len(a), dtype=np.bool_) if action is None else a == action
            self._trees.append(cKDTree(metric.scale(s[mask])) if mask.any() else None)
            self._deltas.append(d[mask])

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return each state plus the change of its nearest same-action transition."""
        return self.query(states, actions)[0]

    def query(self, states: FloatArray, actions: IntArray) -> tuple[FloatArray, BoolArray]:
        """The prediction; known where the action was ever recorded."""
        s = np.asarray(states, dtype=np.float64)
        out = s.copy()
        known = np.zeros(len(s), dtype=np.bool_)
        for action in np.unique(actions):
            tree = self._trees[int(action)]
            if tree is None:
                continue  # never recorded: unknown
            rows = np.flatnonzero(actions == action)
            _, index = tree.query(self.metric.scale(s[rows]), p=self.metric.p)
            out[rows] = s[rows] + self._deltas[int(action)][index]
            known[rows] = True
        if self.angles is not None:
            out[:, self.angles] = wrap(out[:, self.angles])
        return out, known

    def describe(self, state: FloatArray, action: int) -> tuple[str, str]:
        """Only a never-recorded action is unknown."""
        return 'action never recorded', 'the action was never recorded'


class DynamicsPredictor:
    """The model's :class:`~selfstab_ros.core.dynamics.LearnedDynamics` as the check's model.

    Unknown where no recorded transition is near (its ``radius`` and ``min_support``).
    """

    name = 'local'

    def __init__(self, dynamics: LearnedDynamics, action_names: Sequence[str] = ()) -> None:
        """Predict with ``dynamics``; ``action_names`` name the actions in descriptions."""
        self.dynamics = dynamics
        self.action_names = tuple(action_names)

    def predict(self, states: FloatArray, actions: IntArray) -> FloatArray:
        """Return the predicted next states."""
        return self.dynamics.predict(states, actions)

    def query(self, states: FloatArray, actions: IntArray) -> tuple[FloatArray, BoolArray]:
        """The prediction and its support rule."""
        q = self.dynamics.query(states, actions)
        return q.next_states, q.known

    def describe(self, state: FloatArray, action: int) -> tuple[str, str]:
        """The attribute farthest off the action's data, and the values near which it is."""
        return (self.dynamics.missing_region(state, action),
                self.dynamics.describe_missing(state, action, self.action_names))


class GlobalPredictor:
    """The global learned model (:class:`~selfstab_ros.core.dynamics_global.GlobalDynamics`).

    The model a strategy planning on it (the ``shield``) believes: one fit per action over the
    whole record, known inside the action's support box and the ``serves`` bounds, at both
    ends of a step. It has no recorded behaviour: a passed nominal outside Z is unknown.
    """

    name = 'global'

    def __init__(self, dynamics: Any, action_names: Sequence[str] = ()) -> None:
        """Predict with ``dynamics``; ``action_names`` name the actions in descriptions."""
        self.dynamics = dynamics
        self.action_names = tuple(action_names)

    def query(self, states: FloatArray, actions: IntArray) -> tuple[FloatArray, BoolArray]:
        """The prediction; known where the action is known and the next state is served."""
        s = np.asarray(states, dtype=np.float64)
        a = np.asarray(actions, dtype=np.int64)
        fitted = a < self.dynamics.n_actions
        out = s.copy()
        known = np.zeros(len(s), dtype=np.bool_)
        if fitted.any():
            rows = np.flatnonzero(fitted)
            out[rows] = self.dynamics.predict(s[rows], a[rows])
            known[rows] = (self.dynamics.known(s[rows], a[rows])
                           & self.dynamics.served(out[rows]))
        return out, known

    def describe(self, state: FloatArray, action: int) -> tuple[str, str]:
        """Why the step is unknown: at the state, or where it would end."""
        if action >= self.dynamics.n_actions:
            return ('nominal outside Z', 'the global model has no recorded behaviour: a '
                    'nominal command passed outside Z has an unknown effect')
        s = np.asarray(state, dtype=np.float64)
        if bool(self.dynamics.known(s[None], [action])[0]):
            nxt = self.dynamics.predict(s[None], [action])[0]
            return self.dynamics.missing(nxt, action, self.action_names)
        return self.dynamics.missing(s, action, self.action_names)


@dataclass(frozen=True)
class Control:
    """What the decision rule publishes at a step: ``kind`` and the action it amounts to.

    ``kind``: ``action`` (a nudge), ``hold`` or ``stop`` (the configured commands), or
    ``nominal`` (the policy's command passes); ``action``: the nudge's action index.
    """

    kind: str
    action: int | None = None
    reason: str = ''


class Controller(Protocol):
    """The decision rule under check: one :class:`Control` per state, from a fresh recovery."""

    def reset(self) -> None:
        """Forget the running recovery (a new sample)."""
        ...

    def control(self, state: FloatArray) -> Control:
        """Decide the step at ``state`` (outside Z, inside L)."""
        ...


class StabilizerController:
    """A bare :class:`Stabilizer` as a controller (no arbiter: no input rules, no nominal)."""

    def __init__(self, stabilizer: Stabilizer) -> None:
        """Control with ``stabilizer``."""
        self.stabilizer = stabilizer
        self.model = stabilizer.model

    def reset(self) -> None:
        """Forget the running recovery."""
        self.stabilizer.reset()

    def control(self, state: FloatArray) -> Control:
        """The stabilizer's decision as a control."""
        d = self.stabilizer.step(state)
        if d.mode is Mode.NUDGE and d.action is not None:
            return Control('action', int(d.action))
        if d.mode is Mode.HOLD:
            return Control('hold', None, d.reason)
        if d.mode is Mode.NOMINAL:
            return Control('nominal', None, d.reason)
        return Control('stop', None, d.reason or 'stop')


@dataclass(frozen=True)
class CommandActions:
    """The action each configured command equals, for stepping the model (None: no action's).

    ``stop`` and ``hold``: the stop and hold commands (the arbiter's ``stop_action`` and
    ``hold_action``); ``nominal``: what a passed nominal is predicted as (the predictor's
    behaviour row, or None: unknown).
    """

    stop: int | None = None
    hold: int | None = None
    nominal: int | None = None


@dataclass(frozen=True)
class SampleOutcome:
    """What one simulated recovery did.

    Attributes:
        start: the start state.
        recovered: whether it reached Z.
        steps: control steps taken.
        reason: why not (``unknown``, ``left L``, the stop reason, ``no Z within N steps``).
        missing: for ``unknown``: where data is missing (region and command).
        detail: for ``unknown``: a sentence naming the values.

    """

    start: tuple[float, ...]
    recovered: bool
    steps: int
    reason: str
    missing: str = ''
    detail: str = ''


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
        examples: a few failed starts (unknown ones first).
        sampled_box: the box the samples were drawn from on the attributes L bounds.
        sampling: how each attribute was drawn, in words.
        missing: for the samples that ended unknown: (where data is missing, count), most
            first.
        radius: the predictor's support radius (inf: every recorded action counts as known).
        outcomes: every sample's outcome, in draw order (for calibration against the world).
        drawn: whether the starts were drawn in ``sampled_box`` (False: given, e.g. recorded).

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
    sampling: str = ''
    missing: tuple[tuple[str, int], ...] = ()
    radius: float = math.inf
    outcomes: tuple[SampleOutcome, ...] = field(default=(), repr=False)
    drawn: bool = True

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
                 f'{[round(v, 4) for v in low]} .. {[round(v, 4) for v in high]}'
                 if self.drawn else f'started from {self.samples} legitimate unsafe states']
        if self.sampling:
            lines.append(f'  {self.sampling}')
        lines += [f'simulated strategy {self.strategy!r} on the learned one-step model '
                  f'{self.predictor!r}',
                  f'recovered: {self.recovered} of {self.samples} ({100 * self.share:.1f}%)']
        if self.recovered:
            lines.append(f'recovery time: mean {self.mean_steps:.1f} steps, max '
                         f'{self.max_steps} steps')
        for reason, n in sorted(self.failures.items(), key=lambda kv: -kv[1]):
            lines.append(f'  not recovered ({reason}): {n}')
        if self.missing and self.predictor == 'global':
            lines.append('where data is missing (outside the recorded support of the action '
                         'or where the model does not apply; record flying there):')
        elif self.missing:
            radius = f'{self.radius:g}' if math.isfinite(self.radius) else 'the radius'
            lines.append(f'where data is missing (no transitions within {radius} of these '
                         'states; record driving there):')
        if self.missing:
            lines += [f'  {where}: {n}' for where, n in self.missing[:limit]]
        failing = [r for r in self.regions if r[2] < r[1]]
        if failing:
            lines.append('worst regions (where each attribute lies against Z):')
            for label, n, ok in failing[:limit]:
                lines.append(f'  {label}: {ok} of {n} recovered ({100 * ok / n:.0f}%)')
        for ex in self.examples[:limit]:
            why = ex.detail or ex.reason
            lines.append(f'  e.g. from {[round(v, 4) for v in ex.start]}: {why} after '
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


def sampling_box(model: SafetyModel) -> tuple[FloatArray, FloatArray]:
    """Return L's bounding box (a CellSet's cells' range); unbounded sides stay infinite.

    Raises:
        ConfigError: when L is neither a box nor a cell set.

    """
    if isinstance(model.legitimate, Box):
        return (np.asarray(model.legitimate.low, dtype=np.float64),
                np.asarray(model.legitimate.high, dtype=np.float64))
    if isinstance(model.legitimate, CellSet):
        cells = model.legitimate.array
        return cells.min(axis=0), cells.max(axis=0)
    raise ConfigError('the continuous check samples box regions only')


def sample_starts(model: SafetyModel, samples: int, seed: int,
                  data: FloatArray | None = None) -> tuple[FloatArray, str]:
    """Draw ``samples`` legitimate unsafe states (see the module docstring); say how.

    ``data``: the recorded states the unbounded attributes are taken from (default: the
    transition store's, else Psi).

    Raises:
        ConfigError: an unbounded attribute and no recorded state, or none drawn.

    """
    low, high = sampling_box(model)
    angles = model.angle_mask
    bounded = np.isfinite(low) & np.isfinite(high) & ~angles
    rest = ~bounded & ~angles
    pool = data
    if pool is None:
        pool = model.transitions.states if len(model.transitions) else model.visited.states
    pool = np.asarray(pool, dtype=np.float64)
    if rest.any() and len(pool) == 0:
        raise ConfigError('L is unbounded and the model holds no recorded states to draw the '
                          'unbounded attributes from')
    rng = np.random.default_rng(seed)
    out = np.empty((0, model.dim))
    for _ in range(1000):
        m = max(4 * samples, 64)
        draw = np.zeros((m, model.dim))
        draw[:, bounded] = rng.uniform(low[bounded], high[bounded], size=(m, int(bounded.sum())))
        draw[:, angles] = rng.uniform(-math.pi, math.pi, size=(m, int(angles.sum())))
        if rest.any():
            draw[:, rest] = pool[rng.integers(len(pool), size=m)][:, rest]
        keep = model.legitimate.contains_many(draw) & ~model.safe.contains_many(draw)
        out = np.concatenate([out, draw[keep]])[:samples]
        if len(out) >= samples:
            break
    if len(out) == 0:
        raise ConfigError('no legitimate unsafe state in the sampled box: Z covers L')
    names = model.state_names
    parts = []
    if bounded.any():
        parts.append(', '.join(names[j] for j in np.flatnonzero(bounded))
                     + ' uniform in L outside Z')
    if angles.any():
        parts.append(', '.join(names[j] for j in np.flatnonzero(angles))
                     + ' uniform in [-pi, pi)')
    if rest.any():
        parts.append(', '.join(names[j] for j in np.flatnonzero(rest))
                     + f' as in a recorded state (of {len(pool)})')
    return out, '; '.join(parts)


def recorded_starts(model: SafetyModel, samples: int, seed: int) -> tuple[FloatArray, str]:
    """Up to ``samples`` recorded states in L outside Z, at random without repetition; say how.

    The states of the model's recorded transitions (else Psi): where the robot has really
    been outside Z.

    Raises:
        ConfigError: no recorded state lies in L outside Z.

    """
    store = model.transitions
    pool = np.asarray(store.states if len(store) else model.visited.states, dtype=np.float64)
    where = 'recorded transitions' if len(store) else 'visited states (Psi)'
    keep = (model.legitimate.contains_many(pool) & ~model.safe.contains_many(pool)
            if len(pool) else np.zeros(0, dtype=np.bool_))
    outside = pool[keep]
    if not len(outside):
        raise ConfigError(f'none of the {len(pool)} {where} lies in L outside Z: nothing to '
                          'start from (--starts box draws starts instead)')
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(outside), min(samples, len(outside)), replace=False)
    return (outside[np.sort(pick)],
            f'{len(pick)} of the {len(outside)} {where} in L outside Z (of {len(pool)})')


def simulate_recovery(controller: Controller | Stabilizer, predictor: Predictor,
                      start: FloatArray, max_steps: int = 200,
                      commands: CommandActions | None = None,
                      action_names: Sequence[str] = ()) -> SampleOutcome:
    """Run one recovery from ``start`` on the predictor (see the module docstring).

    Each step asks the controller (a fresh recovery per sample), steps the predictor under
    what it publishes (``commands`` say which action the stop and hold commands and a passed
    nominal amount to) and ends at Z (recovered), outside L, at an unknown step or after
    ``max_steps``.
    """
    ctl: Controller = StabilizerController(controller) if isinstance(
        controller, Stabilizer) else controller
    model = _model_of(ctl)
    cmds = commands or CommandActions()
    names = tuple(action_names) or tuple(model.actions)
    ctl.reset()
    s = np.asarray(start, dtype=np.float64).copy()
    begin = tuple(float(v) for v in start)
    for step in range(max_steps + 1):
        if not model.legitimate.contains(s):
            return SampleOutcome(begin, False, step, 'left L')
        if model.safe.contains(s):
            return SampleOutcome(begin, True, step, '')
        if step == max_steps:
            break
        c = ctl.control(s)
        action, what = _stepped(c, cmds, names)
        if action is None:
            return SampleOutcome(begin, False, step, what or 'stop')
        nxt, known = predictor.query(s[None, :], np.asarray([action], dtype=np.int64))
        if not bool(known[0]):
            region, detail = predictor.describe(s, action)
            return SampleOutcome(begin, False, step, 'unknown', f'{region} ({what})', detail)
        if not np.all(np.isfinite(nxt[0])):
            return SampleOutcome(begin, False, step, 'the model predicted a non-finite state')
        s = nxt[0]
    return SampleOutcome(begin, False, max_steps, f'no Z within {max_steps} steps')


def _model_of(controller: Controller) -> SafetyModel:
    model = getattr(controller, 'model', None)
    if not isinstance(model, SafetyModel):
        raise ConfigError('the controller under check names no model')
    return model


def _stepped(c: Control, cmds: CommandActions, names: Sequence[str]) -> tuple[int | None, str]:
    """The action the model steps under for control ``c`` (None: the sample ends) and a name."""
    if c.kind == 'action' and c.action is not None:
        return c.action, names[c.action] if c.action < len(names) else str(c.action)
    if c.kind == 'hold':
        return (cmds.hold, 'hold command') if cmds.hold is not None else (
            None, 'the hold command is no action of the model: its effect is unknown')
    if c.kind == 'nominal':
        return (cmds.nominal, 'nominal command') if cmds.nominal is not None else (
            None, 'the nominal command passes outside Z: its effect is unknown')
    if cmds.stop is not None:
        return cmds.stop, 'stop command'
    return None, c.reason or 'stop'


def check_continuous(model: SafetyModel, predictor: Predictor,
                     controller: Controller | StabilizerConfig, *, samples: int = 500,
                     max_steps: int = 200, seed: int = 0, data: FloatArray | None = None,
                     commands: CommandActions | None = None,
                     strategy: str | None = None,
                     starts: FloatArray | None = None,
                     sampling: str | None = None) -> ContinuousReport:
    """Check eq. (3) on ``samples`` legitimate unsafe states under a learned predictor.

    ``controller``: the decision rule (a :class:`StabilizerConfig` builds a bare stabilizer on
    ``model``); ``commands``: what the stop and hold commands and a passed nominal step the
    model under; ``strategy``: its name in the report (default: the config's); ``starts``:
    the start states (default: ``samples`` drawn by :func:`sample_starts`), ``sampling``: how
    they were chosen, for the report.

    Raises:
        ConfigError: no safe visited state, no legitimate unsafe state could be drawn, or bad
            arguments.

    """
    if samples <= 0 or max_steps <= 0:
        raise ConfigError(f'samples and max_steps must be > 0, got {samples}, {max_steps}')
    if len(model.safe_visited()) == 0:
        raise ConfigError('the model has no safe visited state (Psi): nothing to recover to; '
                          'learn from logs first')
    if isinstance(controller, StabilizerConfig):
        strategy = strategy or controller.strategy
        controller = StabilizerController(Stabilizer(model, controller))
    drawn = starts is None
    if starts is None:
        starts, how = sample_starts(model, samples, seed, data)
    else:
        starts, how = np.asarray(starts, dtype=np.float64), sampling or 'every given start'
    outcomes = [simulate_recovery(controller, predictor, start, max_steps, commands)
                for start in starts]
    return summarize(model, outcomes, predictor, strategy or '?', how, drawn)


def summarize(model: SafetyModel, outcomes: Sequence[SampleOutcome], predictor: Predictor,
              strategy: str, sampling: str = '', drawn: bool = True) -> ContinuousReport:
    """The report of simulated recoveries (``drawn``: the starts were drawn, not given)."""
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
    missing: dict[str, int] = {}
    for o in outcomes:
        if not o.recovered:
            failures[o.reason] = failures.get(o.reason, 0) + 1
            if o.missing:
                missing[o.missing] = missing.get(o.missing, 0) + 1
    failed = sorted((o for o in outcomes if not o.recovered),
                    key=lambda o: o.reason != 'unknown')
    low, high = sampling_box(model)
    dynamics = getattr(predictor, 'dynamics', None)
    return ContinuousReport(
        predictor=predictor.name, strategy=strategy, samples=len(outcomes),
        recovered=len(ok), mean_steps=float(np.mean([o.steps for o in ok])) if ok else 0.0,
        max_steps=max((o.steps for o in ok), default=0), failures=failures,
        regions=tuple(ordered), examples=tuple(failed[:10]),
        sampled_box=(tuple(float(v) for v in low), tuple(float(v) for v in high)),
        sampling=sampling, drawn=drawn,
        missing=tuple(sorted(missing.items(), key=lambda kv: (-kv[1], kv[0]))),
        radius=float(dynamics.radius) if isinstance(dynamics, LearnedDynamics) else math.inf,
        outcomes=tuple(outcomes))
