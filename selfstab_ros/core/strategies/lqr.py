"""A closed-loop controller learned from the recorded transitions, and its fused rollouts.

:class:`LearnedLQR` linearises the global learned model
(:class:`~selfstab_ros.core.dynamics_global.GlobalDynamics`) at the operating point where
every attribute is 0 (for a lander: upright, still, over the pad) by finite differences,
solves the discrete Riccati equation for a value matrix P, and at run time plays the action
whose predicted next state has the lowest ``e' P e`` to a target (the error of the position
attributes clipped). Nothing in it is a robot's physics: the coupling "tilt, then the thrust
pushes sideways" comes out of the learned A and B.

:func:`closed_loop` rolls many controllers out at once on the model: each row holds a prefix
action for some steps, then follows the LQR to its own target. The first ``fine`` steps are
stepped one by one, later ones in blocks of ``hold`` (one model step standing for ``hold``
control steps), so 150 control steps cost 70 model steps of a few numpy calls on all rows.
Angles are not wrapped inside a rollout (the features are periodic).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.dynamics_global import GlobalDynamics
from selfstab_ros.core.errors import ConfigError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class LearnedLQR:
    """A discrete-action controller: greedy descent of an LQR value of the learned model.

    Args:
        dynamics: the global learned model.
        controlled: the attributes the controller drives to its target (others: free).
        idle: the action with no effect (the linearisation's base).
        thrust: the action whose share ``u0`` cancels the idle drift of ``lift``.
        sides: two actions that act in opposite senses: one input ``(b - a) / 2``.
        lift: the attribute the thrust holds against the idle drift (a lander's vy).
        clip: (attribute, bound) pairs: the error of these is clipped to +-bound (far
            targets are approached at a bounded pace).
        q, r: the state and input weights.

    """

    def __init__(self, dynamics: GlobalDynamics, controlled: Sequence[int], *, idle: int,
                 thrust: int, sides: tuple[int, int], lift: int,
                 clip: Sequence[tuple[int, float]] = (), q: float = 1.0, r: float = 1.0,
                 eps: float = 1e-4) -> None:
        """Linearise ``dynamics`` and solve the Riccati equation."""
        import scipy.linalg

        ctl = np.asarray(controlled, dtype=np.int64)
        dim = dynamics.dim
        if lift not in ctl:
            raise ConfigError('the learned LQR needs its lift attribute among the controlled')
        s0 = np.zeros((1, dim))

        def effect(states: FloatArray, action: int) -> FloatArray:
            out: FloatArray = dynamics.predict(states, np.full(len(states), action))
            return out[:, ctl]

        base = {a: effect(s0, a)[0] for a in {idle, thrust, *sides}}
        lift_at = list(ctl).index(lift)
        drift = base[idle][lift_at]
        gain = base[thrust][lift_at] - drift
        self.u0 = float(np.clip(-drift / gain, 0.0, 1.0)) if gain else 0.0

        def jacobian(action: int) -> FloatArray:
            pert = np.repeat(s0, len(ctl), 0)
            pert[np.arange(len(ctl)), ctl] += eps
            out: FloatArray = (effect(pert, action) - base[action][None]).T / eps
            return out

        a_mat = (1.0 - self.u0) * jacobian(idle) + self.u0 * jacobian(thrust)
        b_mat = np.stack([base[thrust] - base[idle], (base[sides[1]] - base[sides[0]]) / 2],
                         1)
        try:
            p_small = scipy.linalg.solve_discrete_are(a_mat, b_mat, q * np.eye(len(ctl)),
                                                      r * np.eye(2))
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ConfigError(f'the learned model gives no LQR solution: {exc}') from None
        #: the value matrix over the whole state (zero outside the controlled attributes)
        self.P: FloatArray = np.zeros((dim, dim))
        self.P[np.ix_(ctl, ctl)] = p_small
        self.controlled = ctl
        self.clip_at = np.asarray([j for j, _ in clip], dtype=np.int64)
        self.clip = np.asarray([b for _, b in clip], dtype=np.float64)


@dataclass(frozen=True)
class Rollouts:
    """Closed-loop rollouts, seen at the end of each ``hold``-step block.

    Attributes:
        states: (n, B, dim) the state at each block end.
        actions: (n, B) the action played into each block end.
        fuel: (n, B) the cumulative fuel at each block end.
        first: (n,) the action of the first step.

    """

    states: FloatArray
    actions: IntArray
    fuel: FloatArray
    first: IntArray


def block_schedule(horizon: int, hold: int, fine: int) -> list[int]:
    """The steps of each model step of a rollout: ``fine`` single steps, then ``hold`` each.

    A rollout's block ends (every ``hold`` steps, ``horizon // hold`` of them) fall where
    these sum to a multiple of ``hold``: the layout a rollout cost reads.
    """
    blocks = max(horizon // hold, 1)
    fine = min(fine - fine % hold, blocks * hold)
    return [1] * fine + [hold] * (blocks - fine // hold)


def closed_loop(dynamics: GlobalDynamics, lqr: LearnedLQR, start: FloatArray,
                prefix: IntArray, prefix_len: IntArray, targets: FloatArray, horizon: int,
                blocked: Sequence[int], fuel: FloatArray, *, hold: int = 5,
                fine: int = 50) -> Rollouts:
    """Roll out rows: ``prefix`` for ``prefix_len`` steps, then the LQR to ``targets``.

    ``targets`` (n, dim): each row's target state (only the controlled attributes count);
    ``blocked``: actions the LQR never plays; ``fuel`` (n_actions,): the fuel of one step of
    each action.
    """
    n, dim = len(prefix), dynamics.dim
    n_act = dynamics.n_actions
    cur = np.repeat(np.asarray(start, dtype=np.float64)[None], n, 0)
    blocks = max(horizon // hold, 1)
    schedule = block_schedule(horizon, hold, fine)
    pts = np.empty((n, blocks, dim))
    acts = np.empty((n, blocks), dtype=np.int64)
    used_at = np.zeros((n, blocks))
    used = np.zeros(n)
    first = np.zeros(n, dtype=np.int64)
    penalty = np.zeros((1, n_act))
    penalty[0, list(blocked)] = np.inf
    rows_flat = np.arange(n) * n_act
    longest = int(prefix_len.max()) if n else 0
    weights, p_mat = dynamics.weights, lqr.P
    phi = np.ones((n, dynamics.feature_dim))
    flat = np.empty((n, n_act * dim))
    err = np.empty((n, dim))
    e = np.empty((n, n_act, dim))
    ep = np.empty((n, n_act, dim))
    value = np.empty((n, n_act))
    clip_at, low, high = lqr.clip_at, -lqr.clip, lqr.clip
    clipped = err[:, clip_at[0]:clip_at[-1] + 1] if len(clip_at) and np.array_equal(
        clip_at, np.arange(clip_at[0], clip_at[-1] + 1)) else None
    body = dynamics.body_frame
    tau = block = 0
    for k, m in enumerate(schedule):
        if body:
            deltas = dynamics.deltas_all(cur)
        else:
            dynamics.features_into(cur, phi)
            np.matmul(phi, weights, out=flat)
            deltas = flat.reshape(n, n_act, dim)
        np.subtract(cur, targets, out=err)
        if clipped is not None:  # a view: clipped in place
            np.maximum(clipped, low, out=clipped)
            np.minimum(clipped, high, out=clipped)
        elif len(clip_at):
            err[:, clip_at] = np.minimum(np.maximum(err[:, clip_at], low), high)
        np.add(err[:, None, :], deltas if m == 1 else deltas * m, out=e)
        np.matmul(e, p_mat, out=ep)
        np.multiply(ep, e, out=ep)
        np.add.reduce(ep, 2, out=value)
        value += penalty
        a_t = value.argmin(1)
        if tau < longest:
            live = tau < prefix_len
            a_t[live] = prefix[live]
        if k == 0:
            first[:] = a_t
        step = deltas.reshape(n * n_act, dim)[rows_flat + a_t]
        cur += step if m == 1 else m * step
        used += m * fuel[a_t]
        tau += m
        if tau % hold == 0:
            pts[:, block] = cur
            acts[:, block] = a_t
            used_at[:, block] = used
            block += 1
    return Rollouts(pts, acts, used_at, first)
