"""A small numpy DQN: an MLP Q-network with hand-written backprop, Adam, replay and Double DQN.

Pure numpy so neither training nor inference needs a deep-learning framework. The network is a
list of ``(W, b)`` layers with ReLU between them and a linear output (one Q-value per action);
the same arrays are what :class:`selfstab_ros.learning.mlp_policy.MlpPolicy` ships and loads.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError

FloatArray = NDArray[np.float64]
Layers = list[tuple[FloatArray, FloatArray]]


def init_layers(sizes: Sequence[int], rng: np.random.Generator) -> Layers:
    """Return layers for ``sizes`` (e.g. 8, 64, 64, 4), uniform +-1/sqrt(fan_in) like torch."""
    if len(sizes) < 2 or any(int(n) < 1 for n in sizes):
        raise ConfigError(f'layer sizes must be >= 2 positive integers, got {list(sizes)!r}')
    layers: Layers = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / np.sqrt(n_in)
        layers.append((rng.uniform(-bound, bound, (n_in, n_out)),
                       rng.uniform(-bound, bound, n_out)))
    return layers


def forward(layers: Layers, x: FloatArray) -> FloatArray:
    """Return the network output for a batch ``x`` of shape (n, n_in)."""
    h = x
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        h = h @ w + b
        if i < last:
            h = np.maximum(h, 0.0)
    return h


def forward_cached(layers: Layers, x: FloatArray) -> tuple[FloatArray, list[FloatArray]]:
    """Return the output and the input of every layer (post-activation), for :func:`backward`."""
    inputs = [x]
    h = x
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        h = h @ w + b
        if i < last:
            h = np.maximum(h, 0.0)
            inputs.append(h)
    return h, inputs


def backward(layers: Layers, inputs: list[FloatArray], grad_out: FloatArray) -> Layers:
    """Return d loss / d (W, b) per layer given d loss / d output (ReLU hidden layers)."""
    grads: Layers = [(np.empty(0), np.empty(0))] * len(layers)
    g = grad_out
    for i in range(len(layers) - 1, -1, -1):
        w, _ = layers[i]
        a = inputs[i]
        grads[i] = (a.T @ g, g.sum(axis=0))
        if i > 0:
            g = (g @ w.T) * (a > 0.0)
    return grads


def huber_grad(error: FloatArray, delta: float) -> FloatArray:
    """Return d/d error of the Huber loss (quadratic within +-delta, linear outside)."""
    return np.clip(error, -delta, delta)


def huber_loss(error: FloatArray, delta: float) -> float:
    """Return the mean Huber loss of the errors."""
    a = np.abs(error)
    quad = np.minimum(a, delta)
    return float(np.mean(0.5 * quad * quad + delta * (a - quad)))


class Adam:
    """Adam over a list of (W, b) layers, updated in place."""

    def __init__(self, layers: Layers, lr: float, beta1: float = 0.9, beta2: float = 0.999,
                 eps: float = 1e-8) -> None:
        """Allocate the moment estimates for ``layers``."""
        if not lr > 0:
            raise ConfigError(f'learning rate must be > 0, got {lr!r}')
        self.lr, self.beta1, self.beta2, self.eps = lr, beta1, beta2, eps
        self.m = [(np.zeros_like(w), np.zeros_like(b)) for w, b in layers]
        self.v = [(np.zeros_like(w), np.zeros_like(b)) for w, b in layers]
        self.t = 0

    def step(self, layers: Layers, grads: Layers) -> None:
        """Apply one update to ``layers`` (in place) from ``grads``."""
        self.t += 1
        c1 = 1.0 - self.beta1 ** self.t
        c2 = 1.0 - self.beta2 ** self.t
        for i, ((w, b), (gw, gb)) in enumerate(zip(layers, grads)):
            for j, (p, g) in enumerate(((w, gw), (b, gb))):
                m, v = self.m[i][j], self.v[i][j]
                m *= self.beta1
                m += (1.0 - self.beta1) * g
                v *= self.beta2
                v += (1.0 - self.beta2) * g * g
                p -= self.lr * (m / c1) / (np.sqrt(v / c2) + self.eps)


class ReplayBuffer:
    """A fixed-size ring buffer of transitions (s, a, r, s', done) in numpy arrays."""

    def __init__(self, capacity: int, state_dim: int) -> None:
        """Allocate ``capacity`` slots."""
        if capacity < 1:
            raise ConfigError(f'replay capacity must be >= 1, got {capacity}')
        self.capacity = capacity
        self.states = np.zeros((capacity, state_dim))
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity)
        self.next_states = np.zeros((capacity, state_dim))
        self.dones = np.zeros(capacity)
        self.size = 0
        self._next = 0

    def __len__(self) -> int:
        return self.size

    def add(self, s: FloatArray, a: int, r: float, s2: FloatArray, done: bool) -> None:
        """Store one transition; ``done`` means s2 is terminal (no bootstrap)."""
        i = self._next
        self.states[i] = s
        self.actions[i] = a
        self.rewards[i] = r
        self.next_states[i] = s2
        self.dones[i] = float(done)
        self._next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, n: int) -> tuple[
            FloatArray, NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
        """Return ``n`` transitions drawn uniformly with replacement."""
        idx = rng.integers(0, self.size, n)
        return (self.states[idx], self.actions[idx], self.rewards[idx], self.next_states[idx],
                self.dones[idx])


@dataclass(frozen=True)
class DqnConfig:
    """DQN hyperparameters (see ``config/lander_training.yaml`` for the values we use).

    Attributes:
        hidden: hidden layer sizes.
        learning_rate: Adam step size.
        gamma: discount factor.
        batch_size: transitions per gradient step.
        buffer_size: replay capacity.
        learning_starts: environment steps before the first gradient step.
        train_every: environment steps per gradient step.
        tau: soft target update rate per gradient step (1.0 with ``target_every`` = hard).
        target_every: gradient steps between target updates.
        double: Double DQN targets (online argmax, target evaluation).
        huber_delta: Huber loss threshold.
        grad_clip: clip of the global gradient norm (0: off).
        eps_start: initial exploration rate.
        eps_end: final exploration rate.
        eps_decay_steps: environment steps of the linear decay.

    """

    hidden: tuple[int, ...] = (64, 64)
    learning_rate: float = 5e-4
    gamma: float = 0.99
    batch_size: int = 64
    buffer_size: int = 100_000
    learning_starts: int = 1_000
    train_every: int = 4
    tau: float = 1e-3
    target_every: int = 1
    double: bool = True
    huber_delta: float = 1.0
    grad_clip: float = 10.0
    eps_start: float = 1.0
    eps_end: float = 0.01
    eps_decay_steps: int = 100_000

    def __post_init__(self) -> None:
        checks = [
            (0.0 < self.gamma <= 1.0, 'gamma must be in (0, 1]'),
            (self.batch_size >= 1, 'batch_size must be >= 1'),
            (self.buffer_size >= self.batch_size, 'buffer_size must be >= batch_size'),
            (self.train_every >= 1, 'train_every must be >= 1'),
            (0.0 < self.tau <= 1.0, 'tau must be in (0, 1]'),
            (self.target_every >= 1, 'target_every must be >= 1'),
            (self.huber_delta > 0, 'huber_delta must be > 0'),
            (self.grad_clip >= 0, 'grad_clip must be >= 0'),
            (0.0 <= self.eps_end <= self.eps_start <= 1.0, 'need 0 <= eps_end <= eps_start <= 1'),
            (self.eps_decay_steps >= 1, 'eps_decay_steps must be >= 1'),
            (self.learning_rate > 0, 'learning_rate must be > 0'),
            (all(int(h) >= 1 for h in self.hidden), 'hidden sizes must be >= 1'),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f'{message}: {self!r}')


class DqnAgent:
    """Online and target Q-networks with epsilon-greedy acting and replay updates."""

    def __init__(self, state_dim: int, n_actions: int, config: DqnConfig,
                 rng: np.random.Generator) -> None:
        """Initialise both networks identically from ``rng``."""
        self.config = config
        self.n_actions = n_actions
        self.rng = rng
        sizes = (state_dim, *config.hidden, n_actions)
        self.online = init_layers(sizes, rng)
        self.target = [(w.copy(), b.copy()) for w, b in self.online]
        self.optimizer = Adam(self.online, config.learning_rate)
        self.buffer = ReplayBuffer(config.buffer_size, state_dim)
        self.steps = 0
        self.updates = 0
        self.last_loss = float('nan')

    def epsilon(self) -> float:
        """Current exploration rate (linear decay over environment steps)."""
        c = self.config
        frac = min(1.0, self.steps / c.eps_decay_steps)
        return c.eps_start + frac * (c.eps_end - c.eps_start)

    def greedy(self, state: FloatArray) -> int:
        """Return argmax_a Q(state, a) under the online network."""
        return int(np.argmax(forward(self.online, state[None, :])[0]))

    def act(self, state: FloatArray) -> int:
        """Return an epsilon-greedy action."""
        if self.rng.random() < self.epsilon():
            return int(self.rng.integers(self.n_actions))
        return self.greedy(state)

    def observe(self, s: FloatArray, a: int, r: float, s2: FloatArray, terminal: bool) -> None:
        """Store a transition and, every ``train_every`` steps, take a gradient step."""
        self.buffer.add(s, a, r, s2, terminal)
        self.steps += 1
        c = self.config
        if self.steps >= c.learning_starts and self.steps % c.train_every == 0 \
                and len(self.buffer) >= c.batch_size:
            self.last_loss = self.update(*self.buffer.sample(self.rng, c.batch_size))

    def td_targets(self, rewards: FloatArray, next_states: FloatArray,
                   dones: FloatArray) -> FloatArray:
        """Return r + gamma * Q_target(s', a*) (Double DQN: a* from the online network)."""
        q_next_target = forward(self.target, next_states)
        if self.config.double:
            best = np.argmax(forward(self.online, next_states), axis=1)
        else:
            best = np.argmax(q_next_target, axis=1)
        q_next = q_next_target[np.arange(len(best)), best]
        return rewards + self.config.gamma * (1.0 - dones) * q_next

    def update(self, states: FloatArray, actions: NDArray[np.int64], rewards: FloatArray,
               next_states: FloatArray, dones: FloatArray) -> float:
        """Take one gradient step on a batch; return its Huber loss."""
        c = self.config
        y = self.td_targets(rewards, next_states, dones)
        q, inputs = forward_cached(self.online, states)
        rows = np.arange(len(actions))
        error = q[rows, actions] - y
        grad_out = np.zeros_like(q)
        grad_out[rows, actions] = huber_grad(error, c.huber_delta) / len(actions)
        grads = backward(self.online, inputs, grad_out)
        if c.grad_clip > 0:
            norm = np.sqrt(sum(float(np.sum(gw * gw) + np.sum(gb * gb)) for gw, gb in grads))
            if norm > c.grad_clip:
                scale = c.grad_clip / norm
                grads = [(gw * scale, gb * scale) for gw, gb in grads]
        self.optimizer.step(self.online, grads)
        self.updates += 1
        if self.updates % c.target_every == 0:
            t = c.tau
            for (w, b), (tw, tb) in zip(self.online, self.target):
                tw *= 1.0 - t
                tw += t * w
                tb *= 1.0 - t
                tb += t * b
        return huber_loss(error, c.huber_delta)
