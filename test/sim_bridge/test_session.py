"""The bridge's pure episode logic on real worlds: two-phase episode ends, excursions, reports."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfstab_ros.learning.qlearning import QTable
from sim_bridge.session import Session, SessionParams, grid_regions, lander_regions, to_json
from sim_bridge.worlds.bullet import direct_client
from sim_bridge.worlds.pybullet_grid import PyBulletGrid
from sim_bridge.worlds.pybullet_lander import PyBulletLander

N, S, E, W, STAY = 0, 1, 2, 3, -1


@pytest.fixture
def grid():
    client = direct_client()
    world = PyBulletGrid(client, 'open')
    yield world
    client.disconnect()


def session(world, **params):
    lay = world.layout
    return Session(world, grid_regions(lay.rows, lay.cols, lay.safe_low, lay.safe_high),
                   SessionParams(**params))


def test_terminal_state_waits_for_its_command(grid):
    s = session(grid, max_steps=3)
    tick = s.start()
    for _ in range(3):
        assert tick.episode == 0 and tick.episode_result is None
        tick = s.command(STAY)
    assert tick.terminal and tick.step == 3
    nxt = s.command(STAY)
    result = nxt.episode_result
    assert result['outcome'] == 'timeout' and result['steps'] == 3 and result['final_cmd'] == -1
    assert result['score'] == -3.0
    assert nxt.episode == 1 and nxt.step == 0 and not nxt.terminal


def test_push_into_the_ring_is_an_excursion_recovered_in_extent_steps(grid):
    s = session(grid)
    s.start()
    grid.reset(options={'cell': (8, 8)})
    s.request_perturbation({'direction': W, 'cells': 4})
    tick = s.command(STAY)
    assert tick.perturbation['after'] == [8.0, 4.0] and tick.perturbation['extent'] == 2.0
    for _ in range(2):
        tick = s.command(E)
    s._episode.outcome = 'timeout'  # end the episode here
    result = s.command(STAY).episode_result
    assert result['excursions'] == [{'start': 1, 'extent': 2.0, 'steps': 2,
                                     'ended': 'recovered', 'recovered': True,
                                     'perturbed': True}]
    assert result['recoveries'] == 1 and result['perturbations'] == 1


def test_push_off_the_grid_scores_like_the_maze(grid):
    s = session(grid, perturb_prob=0.0)
    s.start()
    grid.reset(options={'cell': (7, 7)})
    s.request_perturbation({'direction': N, 'cells': 10})
    tick = s.command(STAY)
    assert tick.terminal and not tick.perturbation['legitimate']
    result = s.command(STAY).episode_result
    assert result['outcome'] == 'illegitimate' and result['score'] == -1000.0


def test_scheduled_perturbation_every_episode(grid):
    s = session(grid, max_steps=4)
    s.schedule(2, {'direction': S, 'cells': 1})
    tick = s.start()
    steps = []
    while s.episodes_done < 3:
        tick = s.command(STAY)
        if tick.perturbation:
            steps.append((tick.episode, tick.perturbation['step']))
    assert steps == [(0, 2), (1, 2), (2, 2)]


def test_bad_commands_count_and_stop(grid):
    s = session(grid)
    start = s.start().state
    tick = s.command(7)
    assert s.bad_commands == 1 and np.array_equal(tick.state, start)


def test_qtable_episodes_reach_the_goal(grid):
    table = QTable.load('config/models/maze_open_qtable.npz')
    s = session(grid, seed=4)
    tick = s.start()
    results = []
    while len(results) < 3:
        tick = s.command(table.action(tick.state))
        if tick.episode_result:
            results.append(tick.episode_result)
    assert [r['outcome'] for r in results] == ['goal'] * 3


def test_lander_regions_and_json():
    client = direct_client()
    try:
        world = PyBulletLander(client)
        s = Session(world, lander_regions(0.4), SessionParams(max_steps=1))
        s.start()
        world.reset(options={'x': 6.0, 'vx': 0.0, 'vy': 0.0})
        tick = s.command(0)  # outside |x| <= 0.4, in L; the last step of the episode
        assert tick.terminal and s.regions.is_legitimate(tick.state)
        assert not s.regions.is_legitimate_and_safe(tick.state)
        result = s.command(0).episode_result
        assert [(x['ended'], x['start']) for x in result['excursions']] == [('episode_end', 1)]
        assert result['excursions'][0]['extent'] == pytest.approx(tick.state[0] - 0.4)
    finally:
        client.disconnect()
    payload = json.loads(to_json({'a': 1}, 3, 1.5))
    assert payload == {'seq': 3, 'stamp': 1.5, 'a': 1}


@pytest.fixture(scope='module')
def shared_grid():
    client = direct_client()
    yield PyBulletGrid(client, 'open')
    client.disconnect()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(-2, 5), st.booleans()), min_size=1, max_size=40),
       st.integers(1, 8))
def test_every_state_gets_one_command_and_episodes_add_up(shared_grid, commands, max_steps):
    """Property: ticks count up by one per command inside an episode; each episode is reported
    once, with as many steps as it had and the sum of its rewards."""
    s = session(shared_grid, max_steps=max_steps, perturb_prob=0.2, seed=1)
    tick = s.start()
    last_step, episode, results = 0, 0, []
    for cmd, push in commands:
        if push:
            s.request_perturbation()
        tick = s.command(cmd)
        if tick.episode_result is not None:
            results.append(tick.episode_result)
            assert tick.episode == episode + 1 and tick.step == 0
            assert tick.episode_result['steps'] == last_step
            assert tick.episode_result['final_cmd'] == cmd
            episode, last_step = tick.episode, 0
        else:
            assert tick.episode == episode and tick.step == last_step + 1
            last_step = tick.step
        assert tick.step <= max_steps
    assert [r['episode'] for r in results] == list(range(len(results)))
    for r in results:
        assert r['outcome'] in ('goal', 'illegitimate', 'timeout')
        assert r['recoveries'] == sum(x['recovered'] for x in r['excursions'])
