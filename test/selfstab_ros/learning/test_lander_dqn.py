import numpy as np
import pytest

from selfstab_ros.core import ConfigError
from selfstab_ros.learning.dqn import (
    Adam,
    DqnAgent,
    DqnConfig,
    ReplayBuffer,
    backward,
    forward,
    forward_cached,
    huber_grad,
    huber_loss,
    init_layers,
)


def _loss(layers, x, actions, y, delta):
    q = forward(layers, x)
    return huber_loss(q[np.arange(len(actions)), actions] - y, delta)


def test_backward_matches_finite_differences():
    rng = np.random.default_rng(0)
    layers = init_layers((5, 7, 6, 3), rng)
    x = rng.normal(size=(9, 5))
    actions = rng.integers(0, 3, 9)
    y = rng.normal(size=9) * 2.0
    delta = 1.0
    q, inputs = forward_cached(layers, x)
    rows = np.arange(9)
    grad_out = np.zeros_like(q)
    grad_out[rows, actions] = huber_grad(q[rows, actions] - y, delta) / 9
    grads = backward(layers, inputs, grad_out)
    eps = 1e-6
    for i, (w, b) in enumerate(layers):
        for param, grad in ((w, grads[i][0]), (b, grads[i][1])):
            flat = param.reshape(-1)
            for k in rng.choice(flat.size, size=min(6, flat.size), replace=False):
                old = flat[k]
                flat[k] = old + eps
                up = _loss(layers, x, actions, y, delta)
                flat[k] = old - eps
                down = _loss(layers, x, actions, y, delta)
                flat[k] = old
                numeric = (up - down) / (2 * eps)
                assert grad.reshape(-1)[k] == pytest.approx(numeric, rel=1e-4, abs=1e-7)


def test_adam_fits_a_small_regression():
    rng = np.random.default_rng(1)
    layers = init_layers((2, 16, 1), rng)
    opt = Adam(layers, 1e-2)
    x = rng.uniform(-1, 1, (128, 2))
    target = (x[:, 0] - 2 * x[:, 1])[:, None]
    first = None
    for _ in range(400):
        out, inputs = forward_cached(layers, x)
        err = out - target
        if first is None:
            first = float(np.mean(err ** 2))
        opt.step(layers, backward(layers, inputs, 2 * err / len(x)))
    final = float(np.mean((forward(layers, x) - target) ** 2))
    assert final < 0.05 * first


def test_replay_buffer_is_a_ring():
    buf = ReplayBuffer(3, 2)
    for i in range(5):
        buf.add(np.full(2, i), i % 2, float(i), np.full(2, i + 1), i == 4)
    assert len(buf) == 3
    assert sorted(buf.rewards.tolist()) == [2.0, 3.0, 4.0]
    s, a, r, s2, d = buf.sample(np.random.default_rng(0), 10)
    assert s.shape == (10, 2) and np.all(s2 == s + 1)


def test_dqn_learns_a_contextual_bandit():
    # One-step episodes: the rewarded action is 0 when s[0] > 0, else 1.
    rng = np.random.default_rng(2)
    cfg = DqnConfig(hidden=(16,), learning_rate=3e-3, batch_size=32, buffer_size=2000,
                    learning_starts=64, train_every=1, tau=0.05, eps_decay_steps=800)
    agent = DqnAgent(2, 2, cfg, rng)
    for _ in range(1500):
        s = rng.uniform(-1, 1, 2)
        a = agent.act(s)
        r = 1.0 if a == (0 if s[0] > 0 else 1) else -1.0
        agent.observe(s, a, r, s, True)
    test = rng.uniform(-1, 1, (200, 2))
    correct = np.mean([agent.greedy(s) == (0 if s[0] > 0 else 1) for s in test])
    assert correct > 0.95


def test_double_dqn_targets_use_the_online_argmax():
    rng = np.random.default_rng(3)
    agent = DqnAgent(2, 2, DqnConfig(hidden=(4,)), rng)
    s2 = rng.normal(size=(5, 2))
    online_best = np.argmax(forward(agent.online, s2), axis=1)
    q_target = forward(agent.target, s2)
    y = agent.td_targets(np.ones(5), s2, np.array([0, 0, 0, 0, 1.0]))
    expected = 1.0 + 0.99 * q_target[np.arange(5), online_best]
    expected[4] = 1.0
    assert np.allclose(y, expected)


@pytest.mark.parametrize('bad', [dict(gamma=0.0), dict(tau=0.0), dict(batch_size=0),
                                 dict(eps_end=0.5, eps_start=0.1), dict(hidden=(0,))])
def test_bad_config_is_rejected(bad):
    with pytest.raises(ConfigError):
        DqnConfig(**bad)
