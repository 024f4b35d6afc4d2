"""The stabilizer on continuous, multi-label state changes: no override inside Z, pushes
mid-recovery detected and eta re-aimed, and incremental learning."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core import (
    Box,
    Metric,
    Mode,
    SafetyModel,
    SignStateChanges,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.worlds import maze

EFFECTS = np.array([(0.0, -0.01), (-0.02, 0.0), (0.0, 0.02), (0.02, 0.0)])  # noop left main right
NOISE = 0.002


class Slider:
    """A 2-D continuous test world: each action adds its effect plus Gaussian noise."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def step(self, state, action):
        return state + EFFECTS[action] + self.rng.normal(0.0, NOISE, 2)


def slider_model(seed=0, n=2000):
    """Omega, Psi and transitions learned from random actions across L, as training would."""
    model = SafetyModel.empty(['noop', 'left', 'main', 'right'],
                              Box.from_bounds((-1.5, -1.5), (1.5, 1.5)),
                              Box.from_bounds((-0.2, -1.0), (0.2, 1.0)), Metric(1.0, (1.0, 0.0)),
                              SignStateChanges.for_attributes(('x', 'y'), 1e-3),
                              visited_cell_size=0.02)
    world = Slider(seed)
    rng = np.random.default_rng(seed + 1)
    s = np.zeros(2)
    for i in range(n):
        if i % 50 == 0:
            s = rng.uniform((-1.0, -0.8), (1.0, 0.8))
        a = int(rng.integers(4))
        s2 = world.step(s, a)
        model.observe(s, a, s2)
        s = s2
    return model


@pytest.fixture(scope='module')
def model():
    return slider_model()


def recover(stabilizer, world, start, shove=None, limit=300):
    """Run one recovery; ``shove`` = (step, vector) pushes the state once mid-recovery."""
    s = np.asarray(start, dtype=float)
    decisions = []
    for t in range(limit):
        if shove is not None and t == shove[0]:
            s = s + shove[1]
        d = stabilizer.step(s)
        decisions.append((s.copy(), d))
        if d.mode is Mode.STOP or (d.mode is Mode.SAFE and not d.recovering):
            return decisions
        action = d.action if d.mode is Mode.NUDGE else 0  # the nominal here: noop
        s = world.step(s, action)
    return decisions


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 3), st.floats(0.25, 1.2), st.sampled_from([-1, 1]),
       st.integers(0, 2**16), st.sampled_from(['greedy', 'lookahead']))
def test_never_overrides_the_nominal_inside_z(model, hysteresis, period, x, side, seed,
                                             strategy):
    stabilizer = Stabilizer(model, StabilizerConfig(strategy=strategy, nudge_period=period,
                                                    exit_hysteresis=hysteresis))
    world = Slider(seed)
    rng = np.random.default_rng(seed)
    s = np.array([side * x, 0.0])
    for _ in range(400):
        d = stabilizer.step(s)
        if d.safe:
            assert d.mode is Mode.SAFE and d.action is None, d
        if d.mode is Mode.STOP:
            break
        action = d.action if d.mode is Mode.NUDGE else int(rng.integers(4))
        s = np.clip(world.step(s, action), -1.4, 1.4)
    assert stabilizer.recoveries_started >= 1


def _grid_every_move_seen(layout: maze.MazeLayout) -> SafetyModel:
    """The maze model of ``layout`` whose Omega saw each move 20 times (Psi still empty)."""
    grid = maze.maze_safety_model(layout)
    moves = np.array(maze.MOVES, dtype=float)
    for a in range(4):
        grid.omega.record_many(np.full(20, a), np.repeat(moves[a:a + 1], 20, axis=0))
    return grid


def test_leaving_z_within_the_hysteresis_continues_the_same_recovery():
    grid = _grid_every_move_seen(maze.PAPER_LAYOUT)
    grid.visited.add_many([(r, c) for r in range(6, 16) for c in range(6, 16)])
    stabilizer = Stabilizer(grid, StabilizerConfig(exit_hysteresis=3))
    started = stabilizer.step([4, 12])
    assert started.mode is Mode.NUDGE and started.event.kind == 'started'
    assert stabilizer.step([5, 12]).mode is Mode.NUDGE
    inside = stabilizer.step([6, 12])
    assert inside.mode is Mode.SAFE and inside.recovering
    back_out = stabilizer.step([5, 12])  # the nominal took it out again, within the window
    assert back_out.mode is Mode.NUDGE and back_out.event is None
    assert back_out.target == started.target and stabilizer.recoveries_started == 1
    for _ in range(2):
        assert stabilizer.step([6, 12]).recovering
    ended = stabilizer.step([6, 12])
    assert ended.event.kind == 'ended' and not ended.recovering
    assert stabilizer.recoveries_started == 1 and stabilizer.recoveries_ended == 1


def test_a_plain_recovery_is_not_mistaken_for_a_push(model):
    for seed in range(20):
        stabilizer = Stabilizer(model, StabilizerConfig(strategy='lookahead'))
        decisions = recover(stabilizer, Slider(seed), (0.6 + 0.02 * seed, 0.0))
        assert decisions[-1][1].event.kind == 'ended', seed
        assert stabilizer.retargets == 0, seed


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.floats(0.3, 0.7), st.sampled_from([-1, 1]),
       st.integers(1, 3), st.integers(0, 2**16))
def test_a_second_shove_mid_recovery_re_aims_eta(model, at, size, direction, period, seed):
    stabilizer = Stabilizer(model, StabilizerConfig(strategy='lookahead', nudge_period=period))
    shove = np.array([direction * size, 0.3])
    decisions = recover(stabilizer, Slider(seed), (0.7, 0.0), shove=(at, shove))
    states = [s for s, _ in decisions]
    before, after = decisions[at - 1][1], decisions[at][1]
    if not after.recovering:  # the shove carried it straight into Z: aborted, not re-aimed
        assert after.event.kind == 'aborted' and 'jumped' in after.event.reason
        return
    assert stabilizer.retargets == 1
    expected, _ = model.safe_visited().nearest_linear(states[at])  # the nearest safe state
    assert after.target == tuple(expected)
    if np.sign(states[at][0]) != np.sign(states[at - 1][0]):
        assert np.sign(after.target[0]) != np.sign(before.target[0])  # eta on the other side


def test_a_rise_in_distance_to_safety_counts_as_a_push_when_configured(model):
    stabilizer = Stabilizer(model, StabilizerConfig(strategy='lookahead', jump_factor=0.0,
                                                    jump_distance=0.1))
    stabilizer.step([0.5, 0.0])
    stabilizer.step([0.52, 0.0])  # drifted a little: no push
    assert stabilizer.retargets == 0
    stabilizer.step([0.8, 0.0])
    assert stabilizer.retargets == 1


def test_learn_adds_targets_without_rebuilding_and_keeps_learned_walls():
    grid = _grid_every_move_seen(maze.MazeLayout('small', 10, 10, (3, 3), (8, 8), (8, 8)))
    grid.visited.add_many([(8.0, 8.0)] + [(float(r), 8.0) for r in range(3, 8)])
    stabilizer = Stabilizer(grid, StabilizerConfig(strategy='field', block_after=1))
    # Learn a wall: a nudge E from (2, 7) changes nothing.
    d = stabilizer.step([2.0, 7.0])
    assert d.mode is Mode.NUDGE
    stabilizer.step([2.0, 7.0])
    walls = stabilizer.strategy.blocked_edges
    assert walls == 1 and stabilizer.recovering
    target = stabilizer.target
    assert target is not None
    tree = stabilizer._targets._tree
    before = stabilizer.target_count
    # Learning mid-recovery (the nominal wandered inside Z elsewhere): new safe states become
    # targets, the recovery and its eta stay, the wall stays, the tree is not rebuilt.
    for c in range(3, 8):
        stabilizer.learn([3.0, float(c)], 'E', [3.0, float(c + 1)])
    assert stabilizer.target_count == before + 5
    assert stabilizer._targets._tree is tree
    assert stabilizer.recovering and stabilizer.target == target
    assert stabilizer.strategy.blocked_edges == walls
    assert stabilizer.strategy.value(np.array([2.0, 3.0])) == 1  # the field saw the new targets
    assert stabilizer.target_for(np.array([2.0, 3.0]))[0].tolist() == [3.0, 3.0]
    assert int(grid.omega.transitions.sum()) == 85 and len(grid.transitions) == 5
    # Learning what is already known changes no target and re-derives nothing.
    field = stabilizer.strategy._field
    stabilizer.learn([3.0, 3.0], 'E', [3.0, 4.0])
    assert stabilizer.strategy._field is field


def test_learning_online_keeps_lookups_exact(model):
    learner = slider_model(seed=5, n=10)
    stabilizer = Stabilizer(learner, StabilizerConfig(strategy='lookahead'))
    world, rng = Slider(9), np.random.default_rng(9)
    s = np.zeros(2)
    for i in range(3000):
        a = int(rng.integers(4))
        s2 = world.step(s, a)
        stabilizer.learn(s, a, s2)
        s = s2 if np.all(np.abs(s2) < 1.0) else rng.uniform(-0.9, 0.9, 2)
        if i % 250 == 0:
            q = rng.uniform(-1.5, 1.5, 2)
            exact = learner.safe_visited().nearest_linear(q)[1]
            assert stabilizer.target_for(q)[1] == pytest.approx(exact)
    assert stabilizer.target_count == len(learner.safe_visited())


def test_rare_jumps_seen_in_training_are_no_push():
    # A 'contact' attribute that flips 0 <-> 1 now and then in training (a lander's leg
    # touching down): far beyond the RMS of its changes, but recorded, so no push.
    model = SafetyModel.empty(['noop', 'left'], Box.from_bounds((-2, -1), (2, 2)),
                              Box.from_bounds((-0.2, -1), (0.2, 2)), Metric(1.0, (1.0, 1.0)),
                              SignStateChanges.for_attributes(('x', 'leg'), 1e-3))
    rng = np.random.default_rng(0)
    for i in range(500):
        s = np.array([rng.uniform(-1, 1), float(i % 50 == 0)])
        leg = 1.0 - s[1] if i % 50 in (0, 1) else s[1]
        model.observe(s, i % 2, [s[0] + (-0.01 if i % 2 else 0.0) + rng.normal(0, 0.001), leg])
    stabilizer = Stabilizer(model, StabilizerConfig(strategy='lookahead', jump_factor=8))
    stabilizer.step([0.5, 0.0])
    stabilizer.step([0.49, 1.0])  # touchdown: the leg flips
    assert stabilizer.retargets == 0
    stabilizer.step([0.9, 1.0])  # x jumps by 0.4: nothing recorded did that
    assert stabilizer.retargets == 1


def test_without_recorded_transitions_only_jump_distance_detects_pushes():
    model = slider_model(n=0)
    model.omega.record_many(np.arange(4).repeat(50), np.repeat(EFFECTS, 50, axis=0))
    model.visited.add_many([[0.1 * k, 0.0] for k in range(-2, 3)])
    quiet = Stabilizer(model, StabilizerConfig(strategy='lookahead'))
    recover(quiet, Slider(0), (0.6, 0.0), shove=(3, np.array([-1.2, 0.0])))
    assert quiet.retargets == 0  # nothing recorded to tell a push from a nudge
    told = Stabilizer(model, StabilizerConfig(strategy='lookahead', jump_distance=0.3))
    recover(told, Slider(0), (0.6, 0.0), shove=(3, np.array([0.6, 0.0])))
    assert told.retargets == 1


def test_learned_targets_wait_for_maintain_not_for_a_decision():
    model = slider_model(seed=3, n=100)
    stabilizer = Stabilizer(model, StabilizerConfig(strategy='lookahead'))
    tree = stabilizer._targets._tree
    rng = np.random.default_rng(4)
    for s in rng.uniform((-0.2, -1.0), (0.2, 1.0), size=(3000, 2)):  # ~2000 new cells
        stabilizer.learn(s, 0, s + np.array([0.001, 0.0]))
    assert stabilizer._targets.needs_rebuild()
    q = np.array([0.9, 0.3])
    d = stabilizer.step(q)  # a decision scans the new targets but does not rebuild
    assert d.recovering and stabilizer._targets._tree is tree
    exact = model.safe_visited().nearest_linear(q)
    assert stabilizer.target_for(q)[1] == pytest.approx(exact[1])
    assert stabilizer.maintain() and stabilizer._targets._tree is not tree
    assert not stabilizer.maintain() and not stabilizer._targets.needs_rebuild()
    assert stabilizer.target_for(q)[1] == pytest.approx(exact[1])
