"""``shield``: long-horizon recovery by model predictive shielding on the recorded transitions.

Recoveries of a dynamic robot take seconds (a lander's about 120 control steps), far beyond
what a short search over action sequences sees. The shield plans over 150 steps with backup
controllers learned from the recorded transitions only:

* the global learned model (:class:`~selfstab_ros.core.dynamics_global.GlobalDynamics`, in the
  spec's feature space; ``depends_on``/``angles``/``serves`` of :class:`ShieldConfig` when the
  model spec declares no ``dynamics:``);
* :class:`~selfstab_ros.core.strategies.lqr.LearnedLQR`, a closed-loop controller of that
  model, aimed at a few hover targets (Z's centre at three altitudes and the current one, and
  the near edge of Z at two altitudes and the current one);
* the *primitives*: "action a held k steps (k in ``prefix_steps``), then the LQR to a
  target", the plain LQRs, a few fixed thrust climbs; each decision rolls out the plain ones,
  the incumbent (the last decision's, shifted by the steps since) and ``samples`` drawn from
  the library, ``horizon`` control steps each, on the model
  (:func:`~selfstab_ros.core.strategies.lqr.closed_loop`), scored by
  :class:`~selfstab_ros.core.strategies.shield_cost.RecoveryCost` against a
  :class:`~selfstab_ros.core.strategies.shield_cost.GroundMap` learned from the recorded
  contacts, and plays the best one's first action.

The rule at each decision outside Z: override, except where the model has no support for any
action at the state (``serves``: e.g. a lander on its legs), when every primitive is
predicted to fail (nothing better to offer) and, with ``keep_nominal``, where the nominal
learned from the commands the shield is shown (:meth:`ShieldStrategy.record_nominal`) is
predicted to reach Z itself (:meth:`ShieldStrategy.nominal_rollout`, then no backup is rolled
out): there the nominal is kept (a nudge with ``keeps_nominal``). A
:class:`~selfstab_ros.core.faults.FaultDetector` judges every applied transition the
supervisor reports (:meth:`ShieldStrategy.witness`); an action it holds broken is neither
played nor planned (a primitive's broken prefix is the idle action; a broken nominal is not
kept: the best primitive plays, or the idle action where the model knows nothing), and with
``fault_response: hands_off`` the nominal is kept while any action is broken.
"""
from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import DynamicsSpec
from selfstab_ros.core.dynamics_global import Bound, GlobalDynamics, parse_bound
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.faults import FaultConfig, FaultDetector, FaultEvent
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.strategies.base import Nudge
from selfstab_ros.core.strategies.geometry import nudge_for
from selfstab_ros.core.strategies.lqr import LearnedLQR, block_schedule, closed_loop
from selfstab_ros.core.strategies.nominal_model import NominalModel
from selfstab_ros.core.strategies.shield_cost import (
    CostConfig,
    GroundMap,
    RecoveryCost,
    Roles,
    z_bounds,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FAULT_RESPONSES = ('replan', 'hands_off')
#: decision times kept for reports (the most recent)
TIMES_KEPT = 100_000
_NAN = math.nan


@dataclass(frozen=True)
class ShieldConfig:
    """The shield's parameters; ``shield.*`` sets the first group, the rest are fixed defaults.

    Attributes:
        horizon: control steps each primitive is rolled out.
        samples: library primitives rolled out per decision besides the plain ones.
        depends_on, angles: the global model's feature space when the model spec declares
            no ``dynamics:`` (empty ``depends_on``: every attribute).
        serves: ``attribute:low:high`` bounds where the global model applies.
        faults: detect actions that stopped working (:mod:`~selfstab_ros.core.faults`).
        fault_response: while an action is broken: ``replan`` without it, or ``hands_off``
            (keep the nominal).
        keep_nominal: learn the nominal from its recorded actions (the ``nominal_k``
            nearest decide) and keep it wherever that learned nominal, rolled out on the
            model, is predicted to reach Z before any failure (judged as the backups are).
        fine, block: the first ``fine`` steps of a rollout are stepped one by one, later
            ones ``block`` at a time.
        targets: the LQR's (x, y) hover targets; a NaN x is ``near`` inside Z's edge on the
            state's side, a NaN y the altitude at the decision (within ``hold_altitude``).
        prefix_steps: how long a primitive holds its first action.
        always_try: (action name, steps, target index) primitives rolled out every time.
        position, velocity, tilt, spin, contacts: the attribute roles (names).
        idle, thrust, sides: the action roles (names): no effect, the lift, two opposed.
        side_fuel: a side action's fuel per step (the thrust's is 1).
        clip: the LQR's position error bound; q, r: its weights.
        ground: judge touchdowns against the learned :class:`GroundMap` (else y = 0).
        cost: the rollout cost; fault: the detector's thresholds.
        seed: the sampler's generator (reseeded from the state at each recovery).

    """

    horizon: int = 150
    samples: int = 16
    depends_on: tuple[str, ...] = ()
    angles: tuple[str, ...] = ()
    serves: tuple[str, ...] = ()
    faults: bool = True
    fault_response: str = 'replan'
    keep_nominal: bool = False
    nominal_k: int = 5
    fine: int = 50
    block: int = 5
    targets: tuple[tuple[float, float], ...] = ((0.0, _NAN), (0.0, 0.2), (0.0, 0.5),
                                                (0.0, 0.9), (_NAN, _NAN), (_NAN, 0.3),
                                                (_NAN, 0.6))
    near: float = 0.1
    hold_altitude: tuple[float, float] = (0.1, 1.0)
    prefix_steps: tuple[int, ...] = (5, 10, 20, 40)
    always_try: tuple[tuple[str, int, int], ...] = (('main', 10, 2), ('main', 20, 2),
                                                    ('main', 10, 5))
    position: tuple[str, str] = ('x', 'y')
    velocity: tuple[str, str] = ('vx', 'vy')
    tilt: str = 'angle'
    spin: str = 'angular_velocity'
    contacts: tuple[str, ...] = ('leg1', 'leg2')
    idle: str = 'noop'
    thrust: str = 'main'
    sides: tuple[str, str] = ('left', 'right')
    side_fuel: float = 0.1
    clip: float = 0.3
    q: float = 1.0
    r: float = 1.0
    ground: bool = True
    cost: CostConfig = field(default_factory=CostConfig)
    fault: FaultConfig = field(default_factory=FaultConfig)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.horizon < self.block or self.block < 1 or self.fine < 0:
            raise ConfigError(f'shield horizon ({self.horizon}) must be >= block '
                              f'({self.block}) >= 1, and fine >= 0')
        if self.samples < 0:
            raise ConfigError(f'shield samples must be >= 0, got {self.samples}')
        if self.fault_response not in FAULT_RESPONSES:
            raise ConfigError(f'shield fault_response must be one of {list(FAULT_RESPONSES)}, '
                              f'got {self.fault_response!r}')
        for entry in self.serves:
            parse_bound(entry)

    def problem(self, model: SafetyModel) -> str | None:
        """Return why the shield cannot serve ``model`` with these roles, or None."""
        names, actions = list(model.state_names), list(model.actions)
        wanted = (*self.position, *self.velocity, self.tilt, self.spin, *self.contacts,
                  *self.depends_on, *self.angles, *(parse_bound(b)[0] for b in self.serves))
        missing = [n for n in dict.fromkeys(wanted) if n not in names]
        if missing:
            return f'the shield needs the state attributes {missing} (have {names})'
        roles = (self.idle, self.thrust, *self.sides, *(a for a, _, _ in self.always_try))
        missing = [a for a in dict.fromkeys(roles) if a not in actions]
        if missing:
            return f'the shield needs the actions {missing} (have {actions})'
        if not isinstance(model.safe, Box):
            return 'the shield needs a box Z'
        if not len(model.transitions):
            return 'the shield plans on recorded transitions; the model carries none'
        return None


@dataclass(frozen=True)
class Primitive:
    """A backup: ``action`` held ``steps`` steps (None: none), then the LQR to ``target``."""

    action: int | None
    steps: int
    target: int


@dataclass
class ShieldStats:
    """What the shield did: decisions, overrides, nominals kept, recent decision times (s)."""

    decisions: int = 0
    overrides: int = 0
    kept: int = 0
    wall: deque[float] = field(default_factory=lambda: deque(maxlen=TIMES_KEPT))
    cpu: deque[float] = field(default_factory=lambda: deque(maxlen=TIMES_KEPT))


def shield_dynamics(model: SafetyModel, config: ShieldConfig) -> GlobalDynamics:
    """Return the global fit of the model's transitions the shield plans on."""
    spec = DynamicsSpec.of_model(model)
    if not spec.declared and config.depends_on:
        spec = DynamicsSpec(tuple(model.state_names), config.depends_on, config.angles)
    bounds = [Bound(*parse_bound(b)) for b in config.serves]
    return GlobalDynamics(model.transitions, spec, serves=bounds)


class ShieldStrategy:
    """Model predictive shielding with learned closed-loop backups (see the module docstring).

    Args:
        model: the safety model (its box Z is the target, its transitions the record).
        config: the parameters.

    """

    name = 'shield'

    def __init__(self, model: SafetyModel, config: ShieldConfig | None = None) -> None:
        """Fit the model, solve the LQR, build the library and the fault detector."""
        cfg = config or ShieldConfig()
        problem = cfg.problem(model)
        if problem is not None:
            raise ConfigError(problem)
        self.config = cfg
        self.model = model
        names, actions = list(model.state_names), list(model.actions)
        x, y = (names.index(n) for n in cfg.position)
        vx, vy = (names.index(n) for n in cfg.velocity)
        self.roles = Roles(x, y, vx, vy, names.index(cfg.tilt))
        self._controlled = (x, y, vx, vy, names.index(cfg.tilt), names.index(cfg.spin))
        self._contacts = np.asarray([names.index(n) for n in cfg.contacts], dtype=np.int64)
        self.idle = actions.index(cfg.idle)
        self._thrust = actions.index(cfg.thrust)
        self._sides = (actions.index(cfg.sides[0]), actions.index(cfg.sides[1]))
        self.fuel = np.zeros(len(actions))
        self.fuel[self._thrust] = 1.0
        for a in self._sides:
            self.fuel[a] = cfg.side_fuel
        self.target_states = np.zeros((len(cfg.targets), model.dim))
        for i, (tx, ty) in enumerate(cfg.targets):
            self.target_states[i, x], self.target_states[i, y] = tx, ty
        every = range(len(actions))
        self.library = [Primitive(a, k, t) for t in range(len(cfg.targets)) for a in every
                        for k in cfg.prefix_steps]
        self.plain = [Primitive(None, 0, t) for t in range(len(cfg.targets))]
        self.plain += [Primitive(actions.index(a), k, t) for a, k, t in cfg.always_try]
        self._z_low, self._z_high = z_bounds(model)
        self.nominal_model = (NominalModel(model.dim, len(actions), k=cfg.nominal_k)
                              if cfg.keep_nominal else None)
        self.stats = ShieldStats()
        self.last_events: tuple[FaultEvent, ...] = ()
        self._fit()
        self._reset_recovery()

    def _fit(self) -> None:
        cfg, model = self.config, self.model
        self.dynamics = shield_dynamics(model, cfg)
        self._fitted_size = len(model.transitions)
        self._stale = False
        self.lqr = LearnedLQR(self.dynamics, self._controlled, idle=self.idle,
                              thrust=self._thrust, sides=self._sides, lift=self.roles.vy,
                              clip=((self.roles.x, cfg.clip), (self.roles.y, cfg.clip)),
                              q=cfg.q, r=cfg.r)
        ground = (GroundMap(model.transitions.next_states, self.roles.x, self.roles.y,
                            self._contacts) if cfg.ground else None)
        self.cost = RecoveryCost(cfg.cost, self._z_low, self._z_high, self.roles, ground)
        old = getattr(self, 'detector', None)
        self.detector = (FaultDetector(self.dynamics, self.idle, cfg.fault)
                         if cfg.faults else None)
        if old is not None and self.detector is not None:
            self.detector.broken = set(old.broken)

    def _reset_recovery(self) -> None:
        self.incumbent: Primitive | None = None
        self._since = 0  # applied transitions seen since the last decision
        self.rng = np.random.default_rng(self.config.seed)

    # --- the stabilizer's hooks ------------------------------------------------------------

    @property
    def broken(self) -> frozenset[int]:
        """The actions the fault detector holds broken now."""
        return frozenset(self.detector.broken) if self.detector is not None else frozenset()

    def witness(self, state: FloatArray, action: int, next_state: FloatArray
                ) -> tuple[FaultEvent, ...]:
        """Judge one applied transition; return the fault verdicts it changed."""
        if self._since >= 0:
            self._since += 1
        if self.detector is None:
            return ()
        event = self.detector.observe(state, int(action), next_state)
        return () if event is None else (event,)

    def reset(self) -> None:
        """A new episode or a new activation: no running plan and no fault verdicts.

        The learned nominal is kept: it is a model of the policy, not of the episode.
        """
        self._reset_recovery()
        if self.detector is not None:
            self.detector.reset()

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """A recovery starts (or a push re-aimed it): the sampler is reseeded from the state.

        So a recovery's decisions do not depend on what came before it. A store that grew
        by a tenth since the fit is refitted here (milliseconds).
        """
        if self._stale and len(self.model.transitions) >= 1.1 * self._fitted_size:
            self._fit()
        self._stale = False
        self._since = -1  # the incumbent (the last recovery's best) is tried as it was
        words = np.frombuffer(np.asarray(state, dtype=np.float64).tobytes(), dtype=np.uint32)
        self.rng = np.random.default_rng([self.config.seed, *words.tolist()])

    def refresh(self) -> None:
        """The model learned more: refit at the next recovery when the store grew enough."""
        self._stale = True

    @property
    def records_nominal(self) -> bool:
        """Whether the shield keeps a model of the nominal (``keep_nominal``)."""
        return self.nominal_model is not None

    def record_nominal(self, state: FloatArray, nominal: int) -> None:
        """Record the nominal's action at ``state`` (the learned nominal's data)."""
        if self.nominal_model is not None:
            self.nominal_model.record(state, int(nominal))

    def nominal_rollout(self, state: FloatArray, nominal: int) -> bool:
        """Whether the learned nominal, rolled out from ``state``, brings the robot back.

        ``nominal`` is played first; then the learned nominal's action is looked up every
        ``block`` steps and held between (a broken action plays as the idle one), judged as
        the backups are: True when it reaches Z before any failure.
        """
        cfg, dyn = self.config, self.dynamics
        hold = cfg.block
        blocks = max(cfg.horizon // hold, 1)
        schedule = block_schedule(cfg.horizon, hold, cfg.fine)
        broken = self.broken
        cur = np.asarray(state, dtype=np.float64)[None].copy()
        pts = np.empty((1, blocks, dyn.dim))
        acts = np.empty((1, blocks), dtype=np.int64)
        used_at = np.zeros((1, blocks))
        used, tau, block, a = 0.0, 0, 0, int(nominal)
        if self.nominal_model is None or not self.nominal_model.ready():
            return False  # nothing learned of the nominal: no prediction
        self.nominal_model.index()  # (re)built when due; the lookups use it
        for m in schedule:
            if tau and tau % hold == 0:
                a = self.nominal_model.lookup(cur[0])
            played = self.idle if a in broken else a
            cur += m * dyn.deltas_all(cur)[0, played]
            used += m * self.fuel[played]
            tau += m
            if tau % hold == 0:
                pts[0, block], acts[0, block], used_at[0, block] = cur[0], played, used
                block += 1
        known = dyn.known(pts.reshape(blocks, -1), acts.reshape(-1)).reshape(1, blocks)
        self.cost(pts, used_at, known)
        return bool(self.cost.ok[0])

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """Outcomes reach the fault detector through :meth:`witness`."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the best primitive's first action (no nominal to keep)."""
        return self._decide(np.asarray(state, dtype=np.float64), target, None)

    def choose_with_nominal(self, state: FloatArray, target: FloatArray,
                            nominal: int) -> Nudge | None:
        """Return the best primitive's first action, or the nominal kept (the shield's rule)."""
        return self._decide(np.asarray(state, dtype=np.float64), target, int(nominal))

    # --- planning --------------------------------------------------------------------------

    def rollouts(self, state: FloatArray, prims: Sequence[Primitive]
                 ) -> tuple[FloatArray, IntArray]:
        """Return the costs and first actions of ``prims`` from ``state`` on the model.

        ``self.cost.ok`` and ``self.cost.failed`` hold each one's outcome afterwards.
        """
        cfg, roles = self.config, self.roles
        blocked = sorted(self.broken)
        prefix = np.asarray([self.idle if p.action is None else p.action for p in prims],
                            dtype=np.int64)
        length = np.asarray([0 if p.action is None else p.steps for p in prims],
                            dtype=np.int64)
        if blocked:  # a broken action plays as the idle one: plan with what it does
            prefix = np.where(np.isin(prefix, blocked), self.idle, prefix)
        goals = self.target_states[[p.target for p in prims]]
        near = np.isnan(goals[:, roles.x])
        if near.any():
            edge = self._z_high[roles.x] if state[roles.x] >= 0 else self._z_low[roles.x]
            inward = -math.copysign(cfg.near, float(state[roles.x]))
            goals[near, roles.x] = edge + inward if math.isfinite(edge) else 0.0
        held = np.isnan(goals[:, roles.y])
        if held.any():
            low, high = cfg.hold_altitude
            goals[held, roles.y] = min(max(float(state[roles.y]), low), high)
        out = closed_loop(self.dynamics, self.lqr, state, prefix, length, goals, cfg.horizon,
                          blocked, self.fuel, hold=cfg.block, fine=cfg.fine)
        n, blocks = out.actions.shape
        known = self.dynamics.known(out.states.reshape(n * blocks, -1),
                                    out.actions.reshape(-1)).reshape(n, blocks)
        return self.cost(out.states, out.fuel, known), out.first

    def candidates(self) -> list[Primitive]:
        """The primitives of one decision: plain, the shifted incumbent, a library sample."""
        prims = list(self.plain)
        inc = self.incumbent
        if inc is not None and inc.action is not None and self._since >= 0:
            left = inc.steps - max(self._since, 1)
            inc = replace(inc, steps=left) if left > 0 else Primitive(None, 0, inc.target)
        if inc is not None and inc not in prims:
            prims.append(inc)
        seen = set(prims)
        count = min(self.config.samples, len(self.library))
        for i in self.rng.choice(len(self.library), count, replace=False):
            if self.library[i] not in seen:
                prims.append(self.library[i])
        return prims

    def _known_anywhere(self, state: FloatArray) -> bool:
        n = self.dynamics.n_actions
        return bool(self.dynamics.known(np.repeat(state[None], n, 0), np.arange(n)).any())

    def _decide(self, state: FloatArray, target: FloatArray, nominal: int | None
                ) -> Nudge | None:
        cpu0, wall0 = time.thread_time(), time.perf_counter()
        stats = self.stats
        stats.decisions += 1
        broken = self.broken
        hands_off = self.config.fault_response == 'hands_off' and bool(broken)
        # replanning, a broken nominal is never kept: it would play what the idle action does
        keepable = nominal is not None and (hands_off or nominal not in broken)
        known = self._known_anywhere(state)
        keep = keepable and (hands_off or not known)
        # where the model knows nothing, the idle action stands in for a broken nominal
        action = nominal if keep else self.idle
        if not keep and known and keepable and nominal is not None and self.records_nominal:
            # the nominal is predicted to bring the robot back itself: leave it in place
            keep = self.nominal_rollout(state, nominal)
            action = nominal if keep else action
        if not keep and (known or nominal is None):
            prims = self.candidates()
            costs, first = self.rollouts(state, prims)
            ok, failed = self.cost.ok, self.cost.failed
            best = int(np.argmin(np.where(ok, costs, costs + 1e6)))
            self.incumbent = prims[best]
            self._since = 0
            action = int(first[best])
            # every primitive is predicted to fail: nothing better to offer than the nominal
            keep = keepable and bool(failed[best])
            action = nominal if keep else action
        stats.wall.append(time.perf_counter() - wall0)
        stats.cpu.append(time.thread_time() - cpu0)
        if action is None:
            return None
        nudge = nudge_for(self.model, action, state, target)
        if keep:
            stats.kept += 1
            return replace(nudge, keeps_nominal=True)
        stats.overrides += 1
        return nudge
