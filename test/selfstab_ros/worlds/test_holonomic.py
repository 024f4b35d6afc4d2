import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.worlds.holonomic import (
    EAST,
    NORTH,
    STOP,
    HolonomicParams,
    HolonomicWorld,
    step_batch,
)


def test_same_seed_same_trajectory():
    runs = []
    for _ in range(2):
        world = HolonomicWorld()
        states = [world.reset(seed=7)]
        for t in range(30):
            if t == 10:
                world.shove()
            states.append(world.step_action(t % 5))
        runs.append(np.array(states))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = HolonomicWorld()
    assert not np.array_equal(other.reset(seed=8), runs[0][0])


def test_tracks_command_and_stops():
    world = HolonomicWorld()
    world.reset(state=np.zeros(4))
    for _ in range(40):
        s = world.step_action(EAST)
    p = world.params
    # Steady state of gain*(c - v) = drag*v.
    assert s[2] == pytest.approx(p.gain * p.cruise / (p.gain + p.drag), rel=1e-3)
    assert s[3] == 0.0 and s[0] > 1.0
    for _ in range(40):
        s = world.step_action(STOP)
    assert abs(s[2]) < 1e-3


def test_shove_changes_velocity_only():
    world = HolonomicWorld()
    before = world.reset(seed=1)
    kick = world.shove()
    after = world.state
    np.testing.assert_array_equal(after[:2], before[:2])
    np.testing.assert_allclose(after[2:] - before[2:], kick)
    lo, hi = world.params.shove_speed
    assert lo <= np.linalg.norm(kick) <= hi
    world.shove(np.array([0.0, -1.0]))
    assert world.state[3] == pytest.approx(after[3] - 1.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4),
       st.lists(st.floats(-2, 2), min_size=2, max_size=2))
def test_batch_equals_single_step(state, cmd):
    world = HolonomicWorld()
    world.reset(state=np.array(state))
    single = world.step(np.array(cmd))
    batch = step_batch(np.array([state]), np.array([cmd]))
    np.testing.assert_allclose(batch[0], single)


def test_acceleration_is_bounded():
    world = HolonomicWorld()
    world.reset(state=np.zeros(4))
    s = world.step_action(NORTH)
    assert s[3] <= world.params.max_accel * world.params.dt + 1e-12


def test_bad_inputs_raise():
    world = HolonomicWorld()
    with pytest.raises(InvalidInputError):
        world.step(np.array([np.nan, 0.0]))
    with pytest.raises(InvalidInputError):
        world.command(9)
    with pytest.raises(InvalidInputError):
        world.reset(state=np.zeros(3))
    with pytest.raises(ConfigError):
        HolonomicParams(dt=0.0)
