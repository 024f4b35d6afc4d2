"""``plan``: state-conditioned recovery planning on recorded transitions (no neural network).

Omega's mean change per action is the same everywhere in the state space, so ``lookahead`` cannot
steer a robot whose action effects depend on where it is (a lander's engines push along its tilt).
Two pieces here use the recorded transitions (s, a, s') of a :class:`TransitionStore` instead:

* :class:`~selfstab_ros.core.dynamics.LearnedDynamics`: the effect of each action near a
  state, from its ``k`` nearest recorded transitions of that action (in the feature space of
  the model spec's ``dynamics:`` key, by default every attribute normalised by the spread of
  the recorded states, within ``radius``), as a ridge-regularised local linear fit or their
  mean change. ``around(state)`` linearises it once around one state (the planner's fast
  path); the prediction is never clipped into the recorded range.
* :class:`PlanStrategy` (``'plan'`` in ``make_strategy``): a short-horizon search over every
  sequence of ``horizon`` actions, each held for ``hold`` control steps (the nudge period nu),
  rolled out on the local fit around the current state with numpy over all sequences at once;
  cost = predicted d_Z at the horizon, plus ``path_weight`` times the mean d_Z along the way,
  a penalty for leaving L, and optional per-attribute safety terms (for the lander: angle and
  vertical speed bands). It returns the first action of the cheapest sequence (model predictive
  control: it replans at every nudge) and falls back to ``lookahead`` where there is no local
  data (or, when the model spec declares its ``dynamics:``, stops: Omega's mean change
  says nothing there), and never starts a sequence with an action the model does not know at
  the state. Two options beyond the one local linear fit:

  - *minimal intervention* (``nominal_margin``): given the nominal command's action
    (``choose_with_nominal``, which the stabilizer calls when it knows it), the nominal is kept,
    no override, when the best sequence that starts with it costs at most ``nominal_margin``
    more than the best of all, or is predicted to end inside Z with no penalty (model
    predictive shielding: override only when the nominal is predicted to do worse);
  - *a nonlinear model* (``refit_depth``): the fit is redone around every predicted state at
    the start of the first ``refit_depth`` planned blocks (the neighbours re-queried there),
    so an action's effect follows the state along the rollout instead of being frozen at its
    start.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics import DynamicsSpec, LearnedDynamics, LocalFit
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.strategies.base import Nudge
from selfstab_ros.core.strategies.cost import PlanCost, SafetyTerm, _Accrued
from selfstab_ros.core.strategies.geometry import nudge_for
from selfstab_ros.core.strategies.lookahead import LookaheadStrategy
from selfstab_ros.core.strategies.nominal_model import NominalModel
from selfstab_ros.core.transitions import TransitionStore

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BETWEEN = ('hold', 'behaviour')
NOMINAL_ROLLOUTS = ('plan', 'behaviour', 'policy')
#: The most action sequences one decision may enumerate (n_actions ** horizon).
MAX_SEQUENCES = 65_536


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :class:`PlanStrategy`.

    Attributes:
        horizon: planned decisions; every sequence of that many actions is tried.
        hold: control steps each planned action is held (set it to the nudge period nu).
        k, radius, min_neighbors, ridge, fit, eps, trim: of the
            :class:`~selfstab_ros.core.dynamics.LearnedDynamics` (its ``k``, ``radius`` and
            ``min_support``: the model spec's ``dynamics:`` values when it declares them).
        path_weight: weight of the mean predicted d_Z along the sequence; > 0 makes the
            planner prefer getting back sooner (with 0 it may put the recovery off forever).
        illegitimate_penalty: cost of a predicted state outside L (plus this times how far).
        safety_terms: extra per-attribute costs, summed over the predicted steps.
        rebuild_growth: rebuild the local model when the store grew by this factor.
        between: what the model predicts for the ``hold - 1`` steps after each nudge:
            ``hold`` (the nudge is held, a hold command) or ``behaviour`` (what the recorded
            transitions near the state did, whatever their action: the nominal policy acting
            between nudges, as the supervisor's ``between_nudges: nominal`` does).
        tail: after the horizon, this many more steps of ``behaviour`` before d_Z is read
            (where the sequence leaves the robot heading, not only where it is).
        nominal_margin: minimal intervention (None: off, every nudge step overrides): keep
            the nominal command when the best sequence that starts with its action costs at
            most this much more than the best sequence, or ends inside Z with no penalty.
        nominal_rollout: how the nominal is predicted for ``nominal_margin``: ``plan`` (its
            action for one block, then the best sequence after it) or ``behaviour`` (its
            action for one block, then what the recorded transitions near each predicted
            state did: the nominal policy going on, when the store recorded it) or
            ``policy`` (its action for one block, then the actions a :class:`NominalModel`
            of the nominal policy predicts at each predicted state: model predictive
            shielding with a learned model of the policy; ``behaviour`` until it holds
            ``policy_k`` pairs).
        policy_capacity, policy_k, policy_rebuild: the :class:`NominalModel`'s capacity,
            k and rebuild interval (``nominal_rollout: policy`` only).
        refit_depth: refit the local model around every predicted state at the start of the
            first ``refit_depth`` blocks after the first (0: one fit around the current
            state for the whole rollout; 1 costs n_actions more fits per decision).
        nominal_progress: keep the nominal only when its rollout is predicted to end closer
            to Z than the current state (or inside it): a nominal hovering outside is not
            kept for ever however small the margin.

    """

    horizon: int = 5
    hold: int = 1
    k: int = 32
    radius: float = math.inf
    min_neighbors: int = 8
    ridge: float = 1e-2
    fit: str = 'linear'
    eps: float = 0.0
    trim: float = 0.0
    path_weight: float = 0.5
    illegitimate_penalty: float = 1000.0
    safety_terms: tuple[SafetyTerm, ...] = field(default=())
    rebuild_growth: float = 1.1
    between: str = 'hold'
    tail: int = 0
    nominal_margin: float | None = None
    nominal_rollout: str = 'plan'
    refit_depth: int = 0
    policy_capacity: int = 20_000
    policy_k: int = 5
    policy_rebuild: int = 1000
    nominal_progress: bool = False

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.hold < 1:
            raise ConfigError(f'planner horizon and hold must be >= 1, got {self.horizon}, '
                              f'{self.hold}')
        for name in ('path_weight', 'illegitimate_penalty'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f'planner {name} must be finite and >= 0, got {value}')
        if self.between not in BETWEEN:
            raise ConfigError(f'planner between must be one of {list(BETWEEN)}, '
                              f'got {self.between!r}')
        if self.tail < 0:
            raise ConfigError(f'planner tail must be >= 0, got {self.tail}')
        if self.nominal_margin is not None and not (
                self.nominal_margin >= 0 and math.isfinite(self.nominal_margin)):
            raise ConfigError(f'planner nominal_margin must be finite and >= 0 (or None), '
                              f'got {self.nominal_margin}')
        if self.nominal_rollout not in NOMINAL_ROLLOUTS:
            raise ConfigError(f'planner nominal_rollout must be one of {list(NOMINAL_ROLLOUTS)}, '
                              f'got {self.nominal_rollout!r}')
        if not 0 <= self.refit_depth < self.horizon:
            raise ConfigError(f'planner refit_depth must be in 0..horizon-1={self.horizon - 1}, '
                              f'got {self.refit_depth}')
        if min(self.policy_capacity, self.policy_k, self.policy_rebuild) < 1:
            raise ConfigError(f'planner policy_capacity, policy_k and policy_rebuild must be '
                              f'>= 1, got {self.policy_capacity}, {self.policy_k}, '
                              f'{self.policy_rebuild}')
        if not self.rebuild_growth >= 1.0:
            raise ConfigError(f'rebuild_growth must be >= 1, got {self.rebuild_growth}')
        terms = tuple(t if isinstance(t, SafetyTerm) else SafetyTerm.from_dict(t)
                      for t in self.safety_terms)
        object.__setattr__(self, 'safety_terms', terms)


@dataclass(frozen=True)
class Plan:
    """The last decision's search result (diagnostics and tests).

    Attributes:
        actions: the cheapest sequence.
        cost: its cost.
        terminal_distance: its predicted d_Z at the horizon.
        local: whether every action's fit was local (False: some used Omega's mean).
        nominal: the nominal's action when it was given, else None.
        nominal_cost: the cost of the best sequence starting with it (nan without one).
        kept_nominal: the nominal was kept (minimal intervention), not overridden.

    """

    actions: tuple[int, ...]
    cost: float
    terminal_distance: float
    local: bool
    nominal: int | None = None
    nominal_cost: float = math.nan
    kept_nominal: bool = False



class PlanStrategy:
    """Short-horizon recovery planning on a local model of the recorded transitions.

    Args:
        model: the safety model (Z, L, metric, Omega for the fallback and diagnostics).
        transitions: the recorded transitions; default ``model.transitions`` when the model
            carries them. Without any, every choice is ``lookahead``'s.
        config: planner parameters; keyword ``options`` override its fields (``horizon=3``),
            ``safety_terms`` may be given as mappings.

    """

    name = 'plan'

    def __init__(self, model: SafetyModel, *, transitions: TransitionStore | None = None,
                 config: PlannerConfig | None = None, **options: Any) -> None:
        """Bind to the model and the store; the local model is built at the first decision."""
        cfg = config or PlannerConfig()
        if options:
            cfg = replace(cfg, **options)
        self.config = cfg
        self.model = model
        self._store = transitions
        self._fallback = LookaheadStrategy(model)
        n_actions = len(model.actions)
        if n_actions ** cfg.horizon > MAX_SEQUENCES:
            raise ConfigError(f'{n_actions} actions over horizon {cfg.horizon} are '
                              f'{n_actions ** cfg.horizon} sequences; at most {MAX_SEQUENCES}')
        self.cost = PlanCost(model, cfg.safety_terms, cfg.illegitimate_penalty)
        self._distance_to_safety = self.cost.distance_to_safety
        self._penalties = self.cost.penalties
        self._local: LearnedDynamics | None = None
        self._declared = DynamicsSpec.of_model(model).declared
        self._stale = False
        self.last_plan: Plan | None = None
        self.fallbacks = 0
        self.decisions = 0
        self.kept = 0
        #: the model of the nominal policy (``nominal_rollout: policy``), else None
        self.nominal_model: NominalModel | None = (
            NominalModel(model.dim, n_actions, capacity=cfg.policy_capacity, k=cfg.policy_k,
                         rebuild_every=cfg.policy_rebuild)
            if cfg.nominal_rollout == 'policy' and cfg.nominal_margin is not None else None)

    @property
    def records_nominal(self) -> bool:
        """Whether :meth:`record_nominal` learns anything (a model of the nominal is kept)."""
        return self.nominal_model is not None

    def record_nominal(self, state: FloatArray, nominal: int) -> None:
        """Record the nominal policy's action at a state (the stabilizer calls it every step)."""
        if self.nominal_model is not None:
            self.nominal_model.record(state, nominal)

    @property
    def transitions(self) -> TransitionStore | None:
        """The store planned on (the explicit one, else the model's, else None)."""
        if self._store is not None:
            return self._store
        store = getattr(self.model, 'transitions', None)
        return store if isinstance(store, TransitionStore) else None

    def local_model(self) -> LearnedDynamics | None:
        """Return the local model, (re)built when the store is new or grew enough."""
        store = self.transitions
        if store is None or len(store) == 0:
            self._local = None
            return None
        local = self._local
        stale = self._stale and local is not None and store.version != local.version
        if (local is None or stale or len(store) > local.size * self.config.rebuild_growth
                or len(store) < local.size):
            c = self.config
            local = LearnedDynamics.for_model(self.model, store, k=c.k, radius=c.radius,
                                              min_support=c.min_neighbors, ridge=c.ridge,
                                              fit=c.fit, eps=c.eps, trim=c.trim)
            self._local = local
        self._stale = False
        return local

    def begin(self, state: FloatArray, target: FloatArray) -> None:
        """Build the local model now rather than at the first nudge."""
        self.local_model()

    def refresh(self) -> None:
        """Rebuild the local model at the next use if the store changed since it was built.

        (Building it over 10^6 transitions takes seconds, so an unchanged store is kept.)
        """
        self._stale = True

    def observe(self, state: FloatArray, nudge: Nudge, next_state: FloatArray) -> None:
        """Planning replans from the observed state at every nudge; nothing to learn here."""

    def choose(self, state: FloatArray, target: FloatArray) -> Nudge | None:
        """Return the first action of the cheapest planned sequence (lookahead without data)."""
        return self._choose(state, target, None)

    def choose_with_nominal(self, state: FloatArray, target: FloatArray,
                            nominal: int) -> Nudge | None:
        """As :meth:`choose`, but keep the nominal's action when it is as good (see the config).

        With ``nominal_margin`` None, or an action index outside the model's, this is
        :meth:`choose`.
        """
        if (self.config.nominal_margin is None
                or not 0 <= nominal < len(self.model.actions)):
            return self._choose(state, target, None)
        return self._choose(state, target, int(nominal))

    def _choose(self, state: FloatArray, target: FloatArray,
                nominal: int | None) -> Nudge | None:
        self.decisions += 1
        local = self.local_model()
        cfg = self.config
        behaviour = (cfg.between == 'behaviour' or cfg.tail > 0
                     or (nominal is not None and cfg.nominal_rollout != 'plan'))
        fit = local.around(state, behaviour=behaviour) if local is not None else None
        n_actions = len(self.model.actions)
        if fit is None or not np.any(fit.local[:n_actions]):
            self.fallbacks += 1
            self.last_plan = None
            if self._declared:  # no action known here: stop rather than trust Omega's mean
                return None
            return self._fallback.choose(state, target)
        s = np.asarray(state, dtype=np.float64)
        if cfg.refit_depth > 0 and local is not None:
            costs, terminal, running = self._rollout_refit(local, fit, s)
        else:
            costs, terminal, running = self._rollout(fit, s)
        horizon = cfg.horizon
        if self._declared:  # never start with an action the model does not know here
            unknown = np.repeat(~fit.local[:n_actions], n_actions ** (horizon - 1))
            costs = np.where(unknown, np.inf, costs)
        best = int(np.argmin(costs))
        digits = tuple(int(best // n_actions ** (horizon - 1 - h)) % n_actions
                       for h in range(horizon))
        if nominal is None:
            self.last_plan = Plan(digits, float(costs[best]), float(terminal[best]),
                                  bool(np.all(fit.local)))
            return self._nudge(digits[0], state, target)
        # sequences whose first action is the nominal's: one contiguous block of indices
        block = n_actions ** (horizon - 1)
        mine = slice(nominal * block, (nominal + 1) * block)
        policy = self.nominal_model
        if cfg.nominal_rollout == 'policy' and policy is not None and policy.ready():
            scale = local.scale if local is not None else None
            own_cost, own_terminal, own_running = self._nominal_then_behaviour(
                fit, s, nominal, policy=policy, scale=scale)
        elif cfg.nominal_rollout != 'plan':
            own_cost, own_terminal, own_running = self._nominal_then_behaviour(fit, s, nominal)
        else:
            own = nominal * block + int(np.argmin(costs[mine]))
            own_cost, own_terminal, own_running = costs[own], terminal[own], running[own]
        keep = self._keeps(s, float(costs[best]), float(own_cost), float(own_terminal),
                           float(own_running))
        self.last_plan = Plan(digits, float(costs[best]), float(terminal[best]),
                              bool(np.all(fit.local)), nominal, float(own_cost), keep)
        if not keep:
            return self._nudge(digits[0], state, target)
        self.kept += 1
        return replace(self._nudge(nominal, state, target), keeps_nominal=True)

    def _keeps(self, state: FloatArray, best: float, cost: float, terminal: float,
               running: float) -> bool:
        """Whether the nominal (cost, terminal d_Z, penalties of its rollout) is kept."""
        if terminal <= 0.0 and running <= 0.0:
            return True  # predicted back inside Z, nothing unsafe on the way
        cfg = self.config
        if cost > best + (cfg.nominal_margin or 0.0):
            return False
        return not cfg.nominal_progress or terminal < float(
            self._distance_to_safety(state[None, :])[0])

    def _rollout(self, fit: LocalFit, state: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Roll every sequence out as a tree (shared prefixes computed once); return costs.

        Level h holds n_actions ** h states; each is expanded into one child per action, and
        the child is stepped ``hold`` times (its action, then ``between``). Sequence index i
        has first action i // n_actions ** (horizon - 1).
        """
        n_actions, cfg = len(self.model.actions), self.config
        dim = len(state)
        behaviour = n_actions  # the fit's extra row, when asked for
        states = state[None, :]
        acc = _Accrued(self.cost)

        for _ in range(cfg.horizon):
            children = np.broadcast_to(states[:, None, :], (len(states), n_actions, dim))
            acc.branch(n_actions)
            children = fit.step_each(children)
            acc.add(children.reshape(-1, dim))
            for _ in range(cfg.hold - 1):
                if cfg.between == 'hold':
                    children = fit.step_each(children)
                else:
                    children = fit.step_action(children.reshape(-1, dim), behaviour).reshape(
                        children.shape)
                acc.add(children.reshape(-1, dim))
            states = children.reshape(-1, dim)
        for _ in range(cfg.tail):
            states = fit.step_action(states, behaviour)
            acc.add(states)
        return acc.result(states, cfg.path_weight, cfg.horizon * cfg.hold + cfg.tail)

    def _nominal_then_behaviour(self, fit: LocalFit, state: FloatArray, nominal: int, *,
                                policy: NominalModel | None = None,
                                scale: FloatArray | None = None
                                ) -> tuple[float, float, float]:
        """Cost, terminal d_Z and penalties of: the nominal for one block, then the behaviour.

        With ``policy``, "the behaviour" is the action the model of the nominal policy
        predicts at each predicted state (else the recorded transitions' behaviour). The same
        cost as a planned sequence's (the same number of steps), so the two compare.
        """
        cfg = self.config
        behaviour = len(self.model.actions)
        s = state[None, :]
        path, running = 0.0, 0.0
        steps = cfg.horizon * cfg.hold + cfg.tail
        for step in range(steps):
            if step < cfg.hold:
                action = nominal
            elif policy is not None:
                action = int(policy.predict(s, scale)[0])
            else:
                action = behaviour
            s = fit.step_action(s, action)
            path += float(self._distance_to_safety(s)[0])
            running += float(self._penalties(s)[0])
        terminal = float(self._distance_to_safety(s)[0])
        return terminal + cfg.path_weight * path / steps + running, terminal, running

    def _rollout_refit(self, local: LearnedDynamics, fit: LocalFit, state: FloatArray
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`_rollout` with the fit redone around each node's state (``refit_depth``).

        Every node of the search tree carries the index of the fit it steps with: the fit
        around the current state at level 0, around its own predicted state at levels
        1..refit_depth, its ancestor's below that.
        """
        n_actions, cfg = len(self.model.actions), self.config
        dim = len(state)
        behaviour = len(fit.offset) > n_actions  # refits carry the rows the first fit has
        gains, biases = fit._gain[None], fit._bias[None]
        node_fit = np.zeros(1, dtype=np.int64)
        states = state[None, :]
        acc = _Accrued(self.cost)

        def step(children: FloatArray, g: FloatArray, b: FloatArray) -> FloatArray:
            out: FloatArray = np.einsum('pad,pade->pae', children, g) + b
            return out

        for level in range(cfg.horizon):
            if 1 <= level <= cfg.refit_depth:
                parent_g, parent_b = gains[node_fit], biases[node_fit]
                new_g, new_b, ok = local.gains_around(states, behaviour=behaviour)
                # an action without local data around a node keeps its parent's fit
                gains = np.where(ok[..., None, None], new_g, parent_g)
                biases = np.where(ok[..., None], new_b, parent_b)
                node_fit = np.arange(len(states), dtype=np.int64)
            g_all, b_all = gains[node_fit], biases[node_fit]
            g, b = g_all[:, :n_actions], b_all[:, :n_actions]
            children = np.broadcast_to(states[:, None, :], (len(states), n_actions, dim))
            acc.branch(n_actions)
            children = step(children, g, b)
            acc.add(children.reshape(-1, dim))
            if cfg.hold > 1 and cfg.between == 'behaviour':
                g = np.broadcast_to(g_all[:, n_actions:n_actions + 1], g.shape)
                b = np.broadcast_to(b_all[:, n_actions:n_actions + 1], b.shape)
            for _ in range(cfg.hold - 1):
                children = step(children, g, b)
                acc.add(children.reshape(-1, dim))
            node_fit = np.repeat(node_fit, n_actions)  # a child steps with its parent's fit
            states = children.reshape(-1, dim)
        g_all, b_all = gains[node_fit], biases[node_fit]
        for _ in range(cfg.tail):
            states = (np.einsum('pd,pde->pe', states, g_all[:, n_actions])
                      + b_all[:, n_actions])
            acc.add(states)
        return acc.result(states, cfg.path_weight, cfg.horizon * cfg.hold + cfg.tail)

    def _nudge(self, action: int, state: FloatArray, target: FloatArray) -> Nudge:
        return nudge_for(self.model, action, state, target)
