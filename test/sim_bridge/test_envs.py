"""The Gymnasium envs: env_checker, same seed same trajectory, the registered ids."""
from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sim_bridge import envs


def rollout(env, seed: int, steps: int = 150):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(4)))
        out.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(out), np.array(rewards), info


@pytest.mark.parametrize('make', [lambda: envs.PyBulletLanderEnv(),
                                  lambda: envs.PyBulletGridEnv('open'),
                                  lambda: envs.PyBulletGridEnv('walls')])
def test_env_checker_passes(make):
    env = make()
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


@pytest.mark.parametrize('env_id, kwargs', [(envs.LANDER_ID, {}),
                                            (envs.GRID_ID, {'layout': 'open'})])
def test_same_seed_same_trajectory(env_id, kwargs):
    env = gymnasium.make(env_id, **kwargs)
    try:
        a, ra, _ = rollout(env, 11)
        b, rb, _ = rollout(env, 11)
        assert np.array_equal(a, b) and np.array_equal(ra, rb)
        c, _, _ = rollout(env, 12)
        assert not (len(a) == len(c) and np.array_equal(a, c))
    finally:
        env.close()


def test_lander_env_truncates_at_its_step_limit():
    env = envs.PyBulletLanderEnv(max_episode_steps=5)
    try:
        env.reset(seed=0)
        for _ in range(5):
            _, _, terminated, truncated, info = env.step(0)
        assert truncated and not terminated and info['outcome'] == 'timeout'
        assert env.observation_space.contains(env.reset(seed=1)[0])
    finally:
        env.close()


def test_grid_env_perturbs_with_its_probability():
    from selfstab_ros.worlds.maze import MazeParams

    env = envs.PyBulletGridEnv('open', rules=MazeParams(perturb_prob=1.0, perturb_max=2))
    try:
        env.reset(seed=0, options={'cell': (10, 10)})
        _, _, _, _, info = env.step(0)
        push = info['perturbation']
        assert push is not None and push['kind'] == 'impulse'
        moved = abs(push['after'][0] - 9) + abs(push['after'][1] - 10)
        assert 1 <= moved <= 2
    finally:
        env.close()
