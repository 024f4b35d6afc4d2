"""The PyBullet worlds with real physics: determinism, walls, perturbations, lander scaling."""
from __future__ import annotations

import math

import numpy as np
import pytest

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.worlds import lander_model as lm
from selfstab_ros.worlds import maze
from selfstab_ros.worlds.heuristic_lander import heuristic_action
from sim_bridge.worlds.base import StepResult, World
from sim_bridge.worlds.bullet import direct_client
from sim_bridge.worlds.pybullet_grid import PyBulletGrid
from sim_bridge.worlds.pybullet_lander import PyBulletLander

N, S, E, W = 0, 1, 2, 3


@pytest.fixture
def client():
    c = direct_client()
    yield c
    c.disconnect()


@pytest.fixture
def lander(client):
    return PyBulletLander(client)


@pytest.fixture
def grid(client):
    return PyBulletGrid(client, 'open')


def run_lander(world: PyBulletLander, seed: int, steps: int = 400) -> np.ndarray:
    state = world.reset(seed=seed)
    states = [state]
    for _ in range(steps):
        result = world.step(heuristic_action(state))
        state = result.state
        states.append(state)
        if result.terminated:
            break
    return np.array(states)


def test_both_worlds_keep_the_protocol(lander, grid):
    for world in (lander, grid):
        assert isinstance(world, World)
        assert world.n_actions >= 4
        state = world.reset(seed=5)
        assert state.shape == (world.state_dim,) and np.array_equal(state, world.state())
        before = world.sim_time
        result = world.step(world.stop_action)
        assert isinstance(result, StepResult) and result.state.shape == (world.state_dim,)
        assert np.all(np.isfinite(result.state)) and math.isfinite(result.reward)
        assert np.array_equal(result.state, world.state()) and world.sim_time > before
        assert world.status()[0] == result.outcome


# --- lander -------------------------------------------------------------------------------


def test_lander_same_seed_same_trajectory(lander, client):
    first = run_lander(lander, 5)
    other = PyBulletLander(direct_client())
    run_lander(other, 9)  # whatever ran before must not matter
    assert np.array_equal(first, run_lander(other, 5))
    assert not np.array_equal(first[:50], run_lander(lander, 6)[:50])


def test_lander_starts_like_gymnasium(lander):
    s = lander.reset(seed=0)
    # Gymnasium: top of the screen above the pad, y about 1.41, random push |v| <= 1000/50/m.
    assert s[0] == pytest.approx(0.0, abs=0.01)
    assert s[1] == pytest.approx(9.4 / lm.HALF_H, abs=0.01)
    push = lm.INITIAL_RANDOM / lm.FPS / lander.mass
    assert abs(s[2]) <= push * lm.HALF_W / lm.FPS + 1e-9
    assert s[6] == s[7] == 0.0


def test_lander_at_rest_on_the_pad_reads_zero_height_and_both_legs(lander):
    s = lander.reset(seed=0, options={'height': 0.3, 'vx': 0.0, 'vy': 0.0})
    for _ in range(200):
        result = lander.step(lm.NOOP)
        if result.terminated:
            break
    assert result.outcome == 'landed'
    s = result.state
    assert s[6] == 1.0 and s[7] == 1.0
    assert abs(s[1]) < 0.01 and abs(s[0]) < 0.01 and abs(s[4]) < 0.01
    assert result.reward == 100.0


def test_lander_scaling_matches_gymnasium(lander):
    lander.reset(seed=0, options={'x': 3.0, 'height': 4.0, 'vx': 2.0, 'vy': -1.0,
                                  'angle': 0.2, 'angular_velocity': 0.5})
    # reset took one 1/50 s noop step, so read back the physical values it holds now.
    (x, vx), (z, vz), (angle, omega) = (
        s[:2] for s in lander.p.getJointStates(lander.body, [0, 1, 2]))
    s = lander.state()
    assert s[0] == pytest.approx(x / 10.0)
    assert s[1] == pytest.approx((z - lander.rest_height) / (20.0 / 3.0))
    assert s[2] == pytest.approx(vx * 10.0 / 50.0)
    assert s[3] == pytest.approx(vz * (20.0 / 3.0) / 50.0)
    assert s[4] == pytest.approx(angle) and s[5] == pytest.approx(20.0 * omega / 50.0)
    assert x == pytest.approx(3.0 + 2.0 / 50, abs=1e-3)


@pytest.mark.parametrize('action, dvx_sign, dangle_sign', [(lm.LEFT, -1, 1), (lm.RIGHT, 1, -1)])
def test_side_engines_push_and_turn_like_gymnasium(lander, action, dvx_sign, dangle_sign):
    lander.reset(seed=0, options={'vx': 0.0, 'vy': 0.0})
    before = lander.state()
    after = lander.step(action).state
    assert np.sign(after[2] - before[2]) == dvx_sign
    assert np.sign(after[5] - before[5]) == dangle_sign


def test_main_engine_beats_gravity(lander):
    lander.reset(seed=0, options={'vx': 0.0, 'vy': 0.0})
    for _ in range(30):
        lander.step(lm.MAIN)
    assert lander.state()[3] > 0.0


def test_free_fall_crashes_and_rewards_follow_v3(lander):
    lander.reset(seed=1)
    prev = lm.shaping(lander.state())
    total = 0.0
    for _ in range(1000):
        result = lander.step(lm.NOOP)
        total += result.reward
        if result.terminated:
            break
        assert result.reward == pytest.approx(lm.shaping(result.state) - prev)
        prev = lm.shaping(result.state)
    assert result.outcome == 'crash' and result.reward == -100.0


def test_reward_costs_fuel():
    s = np.zeros(8)
    assert lm.step_reward(0.0, s, 1.0, 0.0, None)[0] == pytest.approx(-0.3)
    assert lm.step_reward(0.0, s, 0.0, 1.0, None)[0] == pytest.approx(-0.03)
    assert lm.step_reward(None, s, 0.0, 0.0, 'illegitimate')[0] == -100.0


def test_heuristic_lands(lander):
    outcomes = []
    for seed in range(3):
        states = run_lander(lander, seed, 1000)
        outcomes.append(states[-1][6] == 1.0 and states[-1][7] == 1.0)
    assert all(outcomes)


def test_shove_is_an_impulse(lander):
    lander.reset(seed=0, options={'vx': 0.0, 'vy': 0.0})
    pert = lander.shove((10.0, 0.0))
    dvx = (pert.after[2] - pert.before[2]) * lm.FPS / lm.HALF_W
    assert dvx == pytest.approx(10.0 / lander.mass, rel=1e-6)
    assert pert.kind == 'shove'


def test_gust_blows_for_its_steps(lander):
    lander.reset(seed=0, options={'vx': 0.0, 'vy': 0.0})
    lander.gust(40.0, 10)
    for _ in range(10):
        lander.step(lm.NOOP)
    vx = lander.state()[2] * lm.FPS / lm.HALF_W
    assert vx == pytest.approx(40.0 * 10 / lm.FPS / lander.mass, rel=0.02)
    lander.step(lm.NOOP)
    assert lander.state()[2] * lm.FPS / lm.HALF_W == pytest.approx(vx, rel=1e-3)


def test_lander_leaving_the_screen_is_illegitimate(lander):
    lander.reset(seed=0, options={'x': 9.9, 'vx': 5.0, 'vy': 0.0})
    result = lander.step(lm.NOOP)
    assert result.terminated and result.outcome == 'illegitimate'
    assert lander.status() == ('illegitimate', -100.0)


def test_lander_rejects_bad_actions(lander):
    lander.reset(seed=0)
    for bad in (4, -1, 1.5, 'x'):
        with pytest.raises(InvalidInputError):
            lander.step(bad)


def test_polygon_mass_of_a_unit_square():
    m = lm.polygon_mass(((0, 0), (1, 0), (1, 1), (0, 1)))
    assert m.area == pytest.approx(1.0)
    assert m.centroid == pytest.approx((0.5, 0.5))
    assert m.inertia == pytest.approx(1.0 / 6.0)


# --- grid robot ---------------------------------------------------------------------------


def test_grid_moves_one_cell_per_action(grid):
    grid.reset(options={'cell': (10, 10)})
    expected = {N: (9, 10), E: (9, 11), S: (10, 11), W: (10, 10)}
    for action, cell in expected.items():
        result = grid.step(action)
        assert tuple(result.state) == cell
    assert tuple(grid.step(maze.STAY).state) == (10, 10)


def test_grid_rewards_follow_the_maze(grid):
    grid.reset(options={'cell': (15, 14)})
    result = grid.step(E)
    assert result.outcome == 'goal' and result.reward == 1000.0 and result.terminated
    grid.reset(options={'cell': (5, 10)})
    assert grid.step(N).reward == -5.0
    grid.reset(options={'cell': (1, 3)})
    result = grid.step(N)
    assert result.outcome == 'illegitimate' and result.reward == -1000.0
    assert tuple(result.state) == (0, 3)


def test_walls_block_the_robot_physically(client):
    world = PyBulletGrid(client, 'walls')
    layout = world.layout
    blocked = [(c, a) for c in layout.cells for a in range(4) if layout.blocked(c, a)]
    assert blocked
    for cell, action in blocked[:: max(1, len(blocked) // 15)]:
        world.reset(options={'cell': cell})
        assert tuple(world.step(action).state) == cell


def test_grid_walk_agrees_with_the_pure_maze(client):
    world = PyBulletGrid(client, 'walls')
    layout = world.layout
    rng = np.random.default_rng(3)
    cell = (8, 8)
    world.reset(options={'cell': cell})
    for _ in range(120):
        action = int(rng.integers(4))
        expected = layout.move(cell, action)
        cell = tuple(int(v) for v in world.step(action).state)
        assert cell == expected
        if not layout.in_grid(cell):
            cell = (8, 8)
            world.reset(options={'cell': cell})


def test_grid_same_seed_same_start(client):
    world = PyBulletGrid(client, 'open')
    starts = [tuple(world.reset(seed=s)) for s in range(5)]
    assert starts == [tuple(world.reset(seed=s)) for s in range(5)]
    assert all(world.layout.is_safe(c) for c in starts)


@pytest.mark.parametrize('cells', [1, 3, 5])
def test_impulse_slides_exactly_k_cells_into_the_unsafe_ring(grid, cells):
    grid.reset(options={'cell': (6, 10)})
    pert = grid.push(N, cells, 'impulse')
    assert tuple(pert.after) == (6 - cells, 10)
    assert grid.layout.distance_to_safety((6 - cells, 10)) == cells
    assert pert.kind == 'impulse' and pert.magnitude[1] > 0  # +y is north


def test_impulse_off_the_grid_ends_the_episode(grid):
    grid.reset(options={'cell': (3, 10)})
    pert = grid.push(N, 6, 'impulse')
    assert tuple(pert.after) == (-3, 10)
    assert grid.status() == ('illegitimate', -1000.0)


def test_walls_stop_an_impulse_but_not_a_displacement(client):
    world = PyBulletGrid(client, 'walls')
    layout = world.layout
    cell, action = next((c, a) for c in layout.cells for a in range(4)
                        if layout.blocked(c, a) and layout.in_grid(layout.move(c, a)))
    world.reset(options={'cell': cell})
    assert tuple(world.push(action, 3, 'impulse').after) == cell
    world.reset(options={'cell': cell})
    dr, dc = maze.MOVES[action]
    assert tuple(world.push(action, 1, 'displacement').after) == (cell[0] + dr, cell[1] + dc)


def test_random_perturbations_are_seeded(grid):
    def pushes(seed):
        grid.reset(options={'cell': (10, 10)})
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(4):
            out.append(tuple(grid.perturb(rng).after))
            grid.reset(options={'cell': (10, 10)})
        return out
    assert pushes(1) == pushes(1)
    assert all(1 <= abs(r - 10) + abs(c - 10) <= 6 for r, c in pushes(2))


def test_sim_time_advances_monotonically(grid, lander):
    for world in (grid, lander):
        world.reset(seed=0)
        t0 = world.sim_time
        world.step(0)
        t1 = world.sim_time
        world.reset(seed=1)
        assert t1 > t0 and world.sim_time >= t1
    assert math.isfinite(grid.sim_time)
