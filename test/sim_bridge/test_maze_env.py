import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.worlds.maze import MazeParams, load_layout
from sim_bridge.maze_env import MazeEnv


@pytest.mark.parametrize('layout', ['open', 'walls'])
def test_env_checker_passes_without_warnings(layout):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check_env(MazeEnv(layout, render_mode='ansi'), skip_render_check=False)
    # The only warning left is about alternative render modes of envs built without make().
    assert [str(w.message) for w in caught if 'spec' not in str(w.message)] == []


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs.tolist()]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs.tolist(), reward, terminated, truncated, info['outcome'],
                    info['perturbation']))
        if terminated or truncated:
            break
    return out


def test_same_seed_same_trajectory_including_perturbations():
    env = MazeEnv('walls', MazeParams(perturb_prob=0.3))
    actions = [int(x) for x in np.random.default_rng(0).integers(0, 4, 80)]
    a, b = rollout(env, 11, actions), rollout(env, 11, actions)
    assert a == b
    assert any(step[5] is not None for step in a[1:])
    assert rollout(env, 12, actions) != a


def test_observations_stay_in_the_space_even_when_pushed_off_the_grid():
    env = MazeEnv('open', MazeParams(perturb_prob=1.0, perturb_max=6))
    for seed in range(30):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(0)
            assert env.observation_space.contains(obs)
            done = terminated or truncated


def test_start_option_bad_action_and_render():
    env = MazeEnv(load_layout('open'), render_mode='ansi')
    obs, _ = env.reset(seed=0, options={'start': (3, 4)})
    assert obs.tolist() == [3, 4]
    art = env.render().splitlines()
    assert art[2 * 3 - 1][2 * 4 - 1] == 'R'
    with pytest.raises(InvalidInputError):
        env.step(4)
    with pytest.raises(InvalidInputError):
        env.reset(options={'start': (15, 15)})
    with pytest.raises(InvalidInputError):
        MazeEnv('open', render_mode='human')
