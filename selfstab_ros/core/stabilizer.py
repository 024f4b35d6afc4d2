"""The step-wise stabilizer: one decision per control step, as a supervisor node needs it.

``Stabilizer.step(state)`` returns a ``Decision``:

* ``SAFE``: Z holds: pass the nominal command through. Nothing is overridden inside Z: during
  the exit-hysteresis window of a recovery the decision is SAFE with ``recovering`` True;
* ``NUDGE``: Z fails and L holds: publish the stabilizing nudge ``action``;
* ``HOLD``: recovering outside Z, but this is not a nudge step (nudge period nu > 1): pass the
  nominal or a hold command;
* ``NOMINAL``: recovering outside Z at a nudge step, but the strategy judged the nominal
  command (given to ``step`` as ``nominal``) as good as its best nudge: pass the nominal, no
  override (minimal intervention; only strategies that implement ``choose_with_nominal``);
* ``STOP``: L fails, or no known action can make progress, or the recovery exceeded its nudge
  budget: publish the stop command.

The target safe state eta is chosen when a recovery starts (the nearest visited safe state) and
kept, as in the paper's Algorithm 1, unless a push mid-recovery moves the state by a change no
action explains: then eta is re-aimed (``retargets``). ``learn`` adds a control step's
transition to the model and the new safe states to the targets, incrementally. ``witness``
shows a strategy that judges transitions (a fault detector: ``shield``) one applied
transition; it returns the fault verdicts that changed.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.faults import FaultEvent
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.pushes import SpreadCache, beyond
from selfstab_ros.core.regions import Box, Region
from selfstab_ros.core.state_changes import GridStateChanges
from selfstab_ros.core.strategies import (
    STRATEGIES,
    NominalAwareStrategy,
    NominalRecorder,
    Nudge,
    RecoveryStrategy,
    TransitionWitness,
    make_strategy,
)
from selfstab_ros.core.validation import as_state
from selfstab_ros.core.visited import VisitedStates

FloatArray = NDArray[np.float64]

#: float64's dtype: the arrays the control loop builds carry this very object, so an identity
#: test answers them in a third of the time of ``dtype != np.float64`` (equality stays the rule)
_FLOAT64 = np.dtype(np.float64)


def membership(region: Region) -> Callable[[list[float], FloatArray], bool]:
    """A membership test for states already validated: the safe step's fast path.

    It takes the state twice, as a list and as an array. On the 2-8 values of a state, plain
    Python comparisons with a Box's bounds cost a fraction of ``Region.contains`` (its checks
    and numpy's per-call overhead): 0.08 against 1.4 us for L and Z on the 8-D model of
    ``selfstab bench core --overhead-only``, which times both in one run. Other regions use
    ``contains``. ``test_arbiter_shortcut`` holds it to the plain safe decision.
    """
    if isinstance(region, Box):
        bounds = tuple(zip(np.asarray(region.low, dtype=np.float64).tolist(),
                           np.asarray(region.high, dtype=np.float64).tolist()))

        def inside(v: list[float], s: FloatArray) -> bool:
            for x, (low, high) in zip(v, bounds):
                if x < low or x > high:
                    return False
            return True
        return inside
    return lambda v, s: region.contains(s)


def membership_of_both(legitimate: Region, safe: Region
                        ) -> Callable[[list[float], FloatArray], bool]:
    """A membership test of L and Z together: Z's box alone when it lies inside L's."""
    in_safe = membership(safe)
    if isinstance(legitimate, Box) and isinstance(safe, Box) and bool(
            np.all(np.asarray(safe.low) >= np.asarray(legitimate.low))
            and np.all(np.asarray(safe.high) <= np.asarray(legitimate.high))):
        return in_safe
    in_legitimate = membership(legitimate)
    return lambda v, s: in_legitimate(v, s) and in_safe(v, s)


class Mode(enum.Enum):
    """What the supervisor should publish this control step."""

    SAFE = 'safe'
    NUDGE = 'nudge'
    HOLD = 'hold'
    NOMINAL = 'nominal'
    STOP = 'stop'


@dataclass(frozen=True)
class StabilizerConfig:
    """Stabilizer parameters, all checked at construction (a bad value raises ConfigError).

    Attributes:
        strategy: a name in ``STRATEGIES``: ``greedy`` (the paper), ``field`` (grids, never
            stalls) or ``lookahead``; whether it can serve a given model is checked by
            :class:`Stabilizer` (see ``strategies_for``).
        nudge_period: nu; during a recovery a nudge is issued every nu-th control step.
        exit_hysteresis: consecutive safe states needed before the recovery is declared ended.
            Inside Z the nominal passes (mode SAFE, ``recovering`` still True); a re-exit within
            the window continues the same recovery.
        max_nudges: give up (STOP) after this many nudges in one recovery; 0 means no limit.
        block_after: for ``field``: consecutive no-change outcomes of a nudge before its edge
            counts as blocked. 1 learns a wall in one bump; the default 2 also tolerates a push
            that exactly cancels a nudge (or an action slip), which would fake a wall.
        target_search: how eta is found: ``kdtree`` (sub-linear) or ``linear`` (the paper's
            scan of Psi, kept as a baseline).
        target_tolerance: eps >= 0: with the KD-tree, eta may be a safe visited state up to
            (1 + eps) times farther than the nearest one. 0 (exact) keeps recovery time ==
            extent on grids; about 0.5 makes 8-D lookups in a large Psi several times faster.
        jump_factor: continuous (multi-label) state changes: a step's change counts as a push
            (eta is re-aimed) when some attribute deviates from the action's mean recorded
            change by more than ``jump_factor`` RMS deviations and by more than twice the 99.9%
            quantile of its recorded deviations (between nudges: for every action). 0 turns
            this test off. Needs recorded transitions (the model's transition store).
        jump_distance: also a push when d_Z rises by more than this in one step (0: off).

    """

    strategy: str = 'greedy'
    nudge_period: int = 1
    exit_hysteresis: int = 1
    max_nudges: int = 0
    block_after: int = 2
    target_search: str = 'kdtree'
    target_tolerance: float = 0.0
    jump_factor: float = 8.0
    jump_distance: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.strategy, str) or self.strategy not in STRATEGIES:
            raise ConfigError(
                f'unknown strategy {self.strategy!r}; choose one of {list(STRATEGIES)}')
        for name, low in (('nudge_period', 1), ('exit_hysteresis', 1), ('max_nudges', 0),
                          ('block_after', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ConfigError(f'{name} must be an integer, got {value!r}')
            if value < low:
                raise ConfigError(f'{name} must be >= {low}, got {value}')
        for name in ('target_tolerance', 'jump_factor', 'jump_distance'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ConfigError(f'{name} must be a number, got {value!r}')
            if not 0.0 <= float(value) < float('inf'):
                raise ConfigError(f'{name} must be finite and >= 0, got {value}')
        if self.target_search not in ('kdtree', 'linear'):
            raise ConfigError(
                f'target_search must be "kdtree" or "linear", got {self.target_search!r}')


@dataclass(frozen=True)
class RecoveryEvent:
    """A recovery started, ended (Z holds again) or was aborted.

    Attributes:
        kind: ``started``, ``ended`` or ``aborted``.
        extent: d_Z right when the recovery started (the extent of perturbation).
        steps: control steps since the start (for ``ended``: the recovery time).
        nudges: nudges issued in this recovery.
        reason: why it was aborted (empty otherwise).

    """

    kind: str
    extent: float
    steps: int
    nudges: int
    reason: str = ''


@dataclass(frozen=True)
class Decision:
    """The stabilizer's answer for one control step (see the module docstring for modes).

    ``event`` is the step's last recovery event; ``events`` all of them in order (a recovery
    that starts and is aborted in the same step has two).
    """

    mode: Mode
    action: int | None
    legitimate: bool
    safe: bool
    distance_to_safety: float
    target: tuple[float, ...] | None = None
    distance_to_target: float | None = None
    sigma: int | None = None
    probability: float = 0.0
    confidence: float = 0.0
    recovering: bool = False
    steps: int = 0
    nudges: int = 0
    event: RecoveryEvent | None = None
    reason: str = ''
    events: tuple[RecoveryEvent, ...] = ()

    def __post_init__(self) -> None:
        if not self.events and self.event is not None:
            object.__setattr__(self, 'events', (self.event,))


#: The decision of every step that is safe outside a recovery (immutable, so shared).
_SAFE = Decision(Mode.SAFE, None, True, True, 0.0)


class PushTest:
    """Whether a state changed since the last step by a change no action explains (a push).

    Single-label (grid) state changes: a change outside Sigma is a push. Multi-label
    (continuous) ones: d_Z rising by more than ``jump_distance``, or a change farther from the
    mean change of the action taken (of every action, when the last step was no nudge) than
    the recorded transitions of that action allow (:func:`change_spread`).
    """

    __slots__ = ('model', 'config', '_grid_moves', '_spread', '_angles')

    def __init__(self, model: SafetyModel, config: StabilizerConfig) -> None:
        """Test the state changes of ``model`` with ``config``'s jump settings."""
        self.model = model
        self.config = config
        changes = model.changes
        self._grid_moves: set[tuple[int, ...]] | None = (
            set(changes.changes) if isinstance(changes, GridStateChanges) else None)
        angles = model.angle_mask
        self._angles = tuple(np.flatnonzero(angles).tolist())
        self._spread = SpreadCache(model.omega.n_actions, model.dim, config.jump_factor, angles)

    def jumped(self, v: list[float], prev: list[float] | None, d_z: float, prev_d_z: float,
               action: int | None) -> bool:
        """Whether ``prev`` -> ``v`` is a push; ``action`` the last nudge's (None: no nudge)."""
        if prev is None:
            return False
        changes = self.model.changes
        if self._grid_moves is not None:
            rounded = []
            for x, y in zip(v, prev):
                d = x - y
                r = round(d)
                if abs(d - r) > 1e-9:
                    return True
                rounded.append(r)
            return tuple(rounded) not in self._grid_moves
        if not changes.multi_label:
            return changes.classify(np.asarray(v) - np.asarray(prev)) == ()
        config = self.config
        if config.jump_distance > 0 and d_z - prev_d_z > config.jump_distance:
            return True
        if config.jump_factor <= 0:
            return False
        means, limits = self.change_spread()
        delta = [x - y for x, y in zip(v, prev)]
        for i in self._angles:  # a turn across +-pi is a small turn, not a push
            delta[i] = (delta[i] + math.pi) % (2.0 * math.pi) - math.pi
        if action is not None:
            return beyond(delta, means[action], limits[action])
        # Between nudges the action is not known: a push is a change no action explains.
        return all(beyond(delta, mean, limit) for mean, limit in zip(means, limits))

    def change_spread(self) -> tuple[list[list[float]], list[list[float]]]:
        """Return :func:`~selfstab_ros.core.pushes.change_spread` of the model's store, cached.

        Refreshed when the store changed by an eighth of its size (at least 64 changes).
        """
        return self._spread.get(self.model.transitions)


class Stabilizer:
    """Step-wise self-stabilization over a SafetyModel."""

    def __init__(self, model: SafetyModel, config: StabilizerConfig | None = None,
                 strategy: RecoveryStrategy | None = None) -> None:
        """Prepare the target index (safe visited states) and the recovery strategy."""
        self.model = model
        self._dim = model.dim  # a model's state dimension is fixed; read on every step
        self._shape = (model.dim,)
        self.config = config or StabilizerConfig()
        options: dict[str, Any] = {}
        if self.config.strategy == 'field':
            options['block_after'] = self.config.block_after
        self.strategy = strategy or make_strategy(self.config.strategy, model, **options)
        self._nominal_aware: NominalAwareStrategy | None = (
            self.strategy if isinstance(self.strategy, NominalAwareStrategy) else None)
        self._record_nominal: Callable[[FloatArray, int], None] | None = (
            self.strategy.record_nominal if isinstance(self.strategy, NominalRecorder)
            and self.strategy.records_nominal else None)
        self._witness: TransitionWitness | None = (
            self.strategy if isinstance(self.strategy, TransitionWitness) else None)
        self._targets = self._build_targets()
        self._in_legitimate = membership(model.legitimate)
        self._in_safe = membership(model.safe)
        self._in_both = membership_of_both(model.legitimate, model.safe)
        self._reset_recovery()
        self.recoveries_started = 0
        self.recoveries_ended = 0
        self.recoveries_aborted = 0
        self.retargets = 0
        self.total_nudges = 0
        self.nominals_kept = 0
        self.last_recovery_time: int | None = None
        self._pushes = PushTest(model, self.config)

    def _build_targets(self) -> VisitedStates:
        targets = self.model.safe_visited()
        targets.rebuild()
        targets.lazy_rebuild = False  # maintain() folds learned targets in, not a decision
        return targets

    def maintain(self) -> bool:
        """Fold targets learned since the last call into the KD-tree; return whether it did.

        :meth:`learn` only appends new targets (a decision scans them linearly); this rebuild
        costs O(n log n) in the targets, so call it where a pause does not matter: between
        recoveries, from a low-rate timer, or from a worker thread that holds the same lock as
        the decisions. Without calls a lookup rebuilds once the unindexed targets outnumber
        the indexed ones (and 50 000).
        """
        if self._targets.needs_rebuild():
            self._targets.rebuild()
            return True
        return False

    def refresh_targets(self) -> None:
        """Re-read the safe visited states and let the strategy re-derive (model learned more).

        Prefer :meth:`learn`, which keeps the targets up to date incrementally.
        """
        self._targets = self._build_targets()
        self.strategy.refresh()

    def learn(self, state: Any, action: int, next_state: Any) -> None:
        """Learn one control step's transition: the model's Omega, Psi and transitions.

        The safe states it adds to Psi become targets at once (appended to the target index,
        which folds them into its KD-tree amortised, never rebuilt per call); the strategy
        re-derives only when targets changed, keeping what it learned itself (the field
        strategy's walls). Safe during a recovery: its target eta stays.

        Raises:
            InvalidInputError: for a malformed state or an unknown action (nothing is learned).

        """
        learned = self.model.learn_step(state, action, next_state)
        if learned.new_states:
            self._targets.add_many(np.asarray(learned.new_states))
            self.strategy.refresh()

    @property
    def target_count(self) -> int:
        """Number of safe visited states available as targets."""
        return len(self._targets)

    @property
    def target(self) -> tuple[float, ...] | None:
        """The running recovery's target eta, or None when no recovery runs."""
        return self._target_tuple

    def _reset_recovery(self) -> None:
        self.recovering = False
        self._target: FloatArray | None = None
        self._extent = 0.0
        self._steps = 0
        self._nudges = 0
        self._safe_run = 0
        self._last: tuple[FloatArray, Nudge] | None = None
        self._prev: list[float] | None = None
        self._target_tuple: tuple[float, ...] | None = None
        self._prev_d_z = 0.0

    def reset(self) -> None:
        """Forget the current recovery (e.g. at a new episode); learned knowledge stays.

        A strategy that judges transitions also forgets its fault verdicts: an action still
        broken is noticed again within its first uses.
        """
        self._reset_recovery()
        if self._witness is not None:
            self._witness.reset()

    @property
    def witnesses(self) -> bool:
        """Whether the strategy judges applied transitions (:meth:`witness` does anything)."""
        return self._witness is not None

    def witness(self, state: FloatArray, action: int, next_state: FloatArray
                ) -> tuple[FaultEvent, ...]:
        """Show the strategy one applied transition; return the fault verdicts it changed.

        The caller (the arbiter) validated both states; ``action`` is what the robot
        executed between them.
        """
        if self._witness is None:
            return ()
        return self._witness.witness(state, action, next_state)

    @property
    def broken_actions(self) -> tuple[int, ...]:
        """The actions the strategy holds broken now (in index order; none without one)."""
        return tuple(sorted(self._witness.broken)) if self._witness is not None else ()

    def target_for(self, state: FloatArray) -> tuple[FloatArray, float]:
        """Return eta for a state: the nearest safe visited state, else the nearest safe point."""
        if len(self._targets):
            if self.config.target_search == 'linear':
                return self._targets.nearest_linear(state)
            return self._targets.nearest(state, self.config.target_tolerance)
        point = self.model.safe.nearest(state, self.model.metric)
        return point, self.model.metric.distance(state, point)

    def stays_safe(self, state: Any) -> bool:
        """Whether :meth:`step` on ``state`` would change nothing and return the SAFE decision.

        True only outside a recovery, with no nominal recorded and no transition judged by
        the strategy, for a finite float64 state of the model's dimension in L and Z: the
        arbiter's safe-state shortcut.
        """
        s = state
        if (self.recovering or self._record_nominal is not None or self._witness is not None
                or type(s) is not np.ndarray
                or (s.dtype is not _FLOAT64 and s.dtype != _FLOAT64) or s.shape != self._shape):
            return False
        v = s.tolist()
        return math.isfinite(sum(v)) and self._in_both(v, s)

    def step(self, state: Any, nominal: int | None = None) -> Decision:
        """Decide this control step for ``state``.

        ``nominal``: the nominal command's action this step, when it is one (None: unknown);
        only a nominal-aware strategy uses it, to keep a nominal as good as its nudge.

        Raises:
            InvalidInputError: for a malformed state (NaN, inf, wrong length); the caller
                publishes its stop command.

        """
        s = state
        dim = self._dim
        if (type(s) is np.ndarray and (s.dtype is _FLOAT64 or s.dtype == _FLOAT64)
                and s.shape == self._shape):
            v = s.tolist()
            if not math.isfinite(sum(v)):  # NaN or inf (or an overflowing sum: check exactly)
                as_state(s, dim)
        else:
            s = as_state(state, dim)
            v = s.tolist()
        if nominal is not None and self._record_nominal is not None:
            self._record_nominal(s, int(nominal))  # the strategy's model of the nominal policy
        legit = self._in_legitimate(v, s)
        safe = legit and self._in_safe(v, s)
        if safe and not self.recovering:
            return _SAFE
        d_z = 0.0 if safe else self.model.safe.distance(s, self.model.metric)
        event: RecoveryEvent | None = None
        if not legit:
            event = self._abort('illegitimate state') if self.recovering else None
            return Decision(Mode.STOP, None, False, False, d_z, event=event,
                            reason='illegitimate: L fails')
        if s is state:
            s = s.copy()  # kept across steps: never alias the caller's buffer
        if not self.recovering:
            self._begin(s, d_z)
            event = RecoveryEvent('started', self._extent, 0, 0)
        else:
            self._steps += 1
            jumped = self._pushes.jumped(v, self._prev, d_z, self._prev_d_z,
                                         None if self._last is None else self._last[1].action)
            if jumped and safe:
                # Carried into Z by a push or an episode reset, not by nudges: that is no
                # self-stabilization, and its step count would be no recovery time.
                aborted = self._abort('state jumped into Z (a push or a reset, not a nudge)')
                return Decision(Mode.SAFE, None, True, True, 0.0, event=aborted,
                                reason=aborted.reason)
            if jumped:
                # Pushed again mid-recovery: the old eta may no longer be the nearest, and the
                # last nudge's outcome says nothing about the world.
                new_target = self.target_for(s)[0]
                self._set_target(new_target)
                self.retargets += 1
                self._last = None
                self.strategy.begin(s, new_target)
            if self._last is not None:
                prev, nudge = self._last
                self.strategy.observe(prev, nudge, s)
                self._last = None
        self._prev = v
        self._prev_d_z = d_z
        target = self._target
        if target is None:  # cannot happen: _begin sets it; kept for the type checker
            raise RuntimeError('stabilizer is recovering without a target')
        d_target = self.model.metric.distance(s, target)
        if safe:
            # Inside Z nothing is overridden: the nominal passes. The hysteresis only delays
            # declaring the recovery ended; leaving Z again within it continues this recovery.
            self._safe_run += 1
            if self._safe_run == 1:
                self.last_recovery_time = self._steps
            if self._safe_run >= self.config.exit_hysteresis:
                ended = RecoveryEvent('ended', self._extent, self.last_recovery_time or 0,
                                      self._nudges)
                self.recoveries_ended += 1
                self._reset_recovery()
                return Decision(Mode.SAFE, None, True, True, 0.0, event=ended)
            return Decision(Mode.SAFE, None, True, True, 0.0, target=self._target_tuple,
                            distance_to_target=d_target, recovering=True, steps=self._steps,
                            nudges=self._nudges, reason='exit hysteresis')
        self._safe_run = 0
        if self._steps % self.config.nudge_period != 0:
            return Decision(Mode.HOLD, None, True, False, d_z, self._target_tuple, d_target,
                            recovering=True, steps=self._steps, nudges=self._nudges,
                            event=event, reason='between nudges')
        if self.config.max_nudges and self._nudges >= self.config.max_nudges:
            aborted = self._abort(f'no recovery after {self._nudges} nudges')
            return Decision(Mode.STOP, None, True, False, d_z, event=aborted,
                            reason=aborted.reason)
        aware = self._nominal_aware
        if aware is not None and nominal is not None:
            chosen = aware.choose_with_nominal(s, target, int(nominal))
        else:
            chosen = self.strategy.choose(s, target)
        if chosen is not None and chosen.keeps_nominal:
            self.nominals_kept += 1
            return Decision(Mode.NOMINAL, chosen.action, True, False, d_z, self._target_tuple,
                            d_target, chosen.sigma, chosen.probability, chosen.confidence,
                            recovering=True, steps=self._steps, nudges=self._nudges,
                            event=event, reason='nominal kept: as good as the best plan')
        if chosen is None:
            aborted = self._abort('no known action makes progress')
            return Decision(Mode.STOP, None, True, False, d_z, event=aborted,
                            events=(event, aborted) if event else (aborted,),
                            reason=aborted.reason)
        self._nudges += 1
        self.total_nudges += 1
        self._last = (s, chosen)
        return Decision(Mode.NUDGE, chosen.action, True, False, d_z, self._target_tuple,
                        d_target, chosen.sigma, chosen.probability, chosen.confidence,
                        recovering=True, steps=self._steps, nudges=self._nudges, event=event)

    def _set_target(self, target: FloatArray) -> None:
        self._target = target
        self._target_tuple = tuple(target.tolist())

    def _begin(self, s: FloatArray, d_z: float) -> None:
        self._reset_recovery()
        self.recovering = True
        target = self.target_for(s)[0]
        self._set_target(target)
        self._extent = d_z
        self.recoveries_started += 1
        self.strategy.begin(s, target)

    def _abort(self, reason: str) -> RecoveryEvent:
        event = RecoveryEvent('aborted', self._extent, self._steps, self._nudges, reason)
        self.recoveries_aborted += 1
        self._reset_recovery()
        return event
