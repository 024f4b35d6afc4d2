from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core import (
    MANHATTAN,
    Box,
    ConfigError,
    FieldStrategy,
    GridStateChanges,
    InvalidInputError,
    Mode,
    SafetyModel,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.worlds import maze

MOVES = np.array(maze.MOVES, dtype=np.int64)  # N S E W


def trained_model(size, safe_low, safe_high, *, noise=0):
    """A grid model whose Omega saw every action and whose Psi holds every safe cell."""
    model = SafetyModel.empty('NSEW', Box.from_bounds((1, 1), (size, size)),
                              Box.from_bounds(safe_low, safe_high), MANHATTAN,
                              GridStateChanges.unit_moves(2))
    for a in range(4):
        model.omega.record_many(np.full(50, a), np.repeat(MOVES[a:a + 1], 50, axis=0))
        if noise:
            model.omega.record_many(np.full(noise, a), np.zeros((noise, 2)))
    cells = [(r, c) for r in range(safe_low[0], safe_high[0] + 1)
             for c in range(safe_low[1], safe_high[1] + 1)]
    model.visited.add_many(np.array(cells, dtype=float))
    return model


class Grid:
    """A test world: cells 1..size, walls as blocked directed moves, leaving the grid ends."""

    def __init__(self, size, walls=frozenset()):
        self.size = size
        self.walls = walls

    def inside(self, cell):
        return 1 <= cell[0] <= self.size and 1 <= cell[1] <= self.size

    def step(self, cell, action):
        if (cell, action) in self.walls:
            return cell
        return (cell[0] + int(MOVES[action][0]), cell[1] + int(MOVES[action][1]))

    def bfs_to(self, targets):
        """Steps from every cell to the nearest target cell through the real walls."""
        dist = {t: 0 for t in targets}
        queue = deque(targets)
        while queue:  # reverse search: x reaches y when step(x, a) == y
            y = queue.popleft()
            for a in range(4):
                x = (y[0] - int(MOVES[a][0]), y[1] - int(MOVES[a][1]))
                if self.inside(x) and x not in dist and self.step(x, a) == y:
                    dist[x] = dist[y] + 1
                    queue.append(x)
        return dist


def run_recovery(stabilizer, world, start, limit=10_000):
    """Drive the world with the stabilizer until SAFE or STOP; return (mode, nudges)."""
    cell, nudges = start, 0
    for _ in range(limit):
        decision = stabilizer.step(np.array(cell, dtype=float))
        if decision.mode in (Mode.SAFE, Mode.STOP):
            return decision, nudges
        if decision.mode is Mode.NUDGE:
            nudges += 1
            cell = world.step(cell, decision.action)
            if not world.inside(cell):
                return stabilizer.step(np.array(cell, dtype=float)), nudges
    raise AssertionError(f'no decision after {limit} steps from {start}')


def test_paper_worked_example():
    model = trained_model(20, (6, 6), (15, 15), noise=3)
    decision = Stabilizer(model).step([2, 12])
    assert decision.mode is Mode.NUDGE
    assert decision.target == (6.0, 12.0)
    assert decision.distance_to_safety == 4.0
    assert model.changes.labels[decision.sigma] == '(1,0)'
    assert model.actions[decision.action] == 'S'
    assert decision.probability == pytest.approx(50 / 53)
    assert decision.event.kind == 'started' and decision.event.extent == 4.0


def test_safe_and_illegitimate_modes():
    stabilizer = Stabilizer(trained_model(20, (6, 6), (15, 15)))
    assert stabilizer.step([10, 10]).mode is Mode.SAFE
    stop = stabilizer.step([0, 10])
    assert stop.mode is Mode.STOP and not stop.legitimate and 'illegitimate' in stop.reason
    assert stabilizer.step([3, 10]).mode is Mode.NUDGE
    aborted = stabilizer.step([21, 10])
    assert aborted.mode is Mode.STOP and aborted.event.kind == 'aborted'
    assert not stabilizer.recovering


@pytest.mark.parametrize('bad', [[np.nan, 3], [np.inf, 3], [1, 2, 3], [], 'ab', None])
def test_bad_states_raise_a_clear_error(bad):
    with pytest.raises(InvalidInputError):
        Stabilizer(trained_model(20, (6, 6), (15, 15))).step(bad)


@settings(max_examples=40, deadline=None)
@given(st.integers(5, 14), st.data(), st.sampled_from(['greedy', 'field']),
       st.integers(0, 20))
def test_open_grid_recovers_in_exactly_d_z_steps(size, data, strategy, noise):
    r0 = data.draw(st.integers(1, size))
    r1 = data.draw(st.integers(r0, size))
    c0 = data.draw(st.integers(1, size))
    c1 = data.draw(st.integers(c0, size))
    model = trained_model(size, (r0, c0), (r1, c1), noise=noise)
    stabilizer = Stabilizer(model, StabilizerConfig(strategy=strategy))
    world = Grid(size)
    for r in range(1, size + 1):
        for c in range(1, size + 1):
            if model.is_safe([r, c]):
                continue
            final, nudges = run_recovery(stabilizer, world, (r, c))
            assert final.mode is Mode.SAFE and final.event.kind == 'ended'
            assert nudges == model.distance_to_safety([r, c]) == final.event.steps


def wall_case():
    """A wall blocks S into the safe square along the whole top edge except at column 6."""
    walls = frozenset(((5, c), 1) for c in range(7, 16))
    return trained_model(20, (6, 6), (15, 15)), Grid(20, walls)


def test_greedy_stalls_on_a_wall_and_field_routes_around_it():
    model, world = wall_case()
    greedy = Stabilizer(model, StabilizerConfig(strategy='greedy', max_nudges=200))
    final, nudges = run_recovery(greedy, world, (3, 12))
    assert final.mode is Mode.STOP and 'no recovery after 200 nudges' in final.reason
    field = Stabilizer(model, StabilizerConfig(strategy='field'))
    final, nudges = run_recovery(field, world, (3, 12))
    assert final.mode is Mode.SAFE
    optimum = world.bfs_to([c for c in np.ndindex(21, 21) if model.is_safe(c)])[(3, 12)]
    assert optimum > model.distance_to_safety([3, 12]) and nudges >= optimum
    # Optimism explores the other end of the wall next; once the whole wall is learned, a
    # recovery from the same place takes the BFS optimum.
    runs = [run_recovery(field, world, (3, 12)) for _ in range(2)]
    assert all(final.mode is Mode.SAFE for final, _ in runs)
    assert runs[-1][1] == optimum


@settings(max_examples=30, deadline=None)
@given(st.integers(6, 12), st.floats(0.0, 0.45), st.integers(0, 2**32 - 1))
def test_field_recovers_wherever_a_path_exists(size, wall_density, seed):
    rng = np.random.default_rng(seed)
    lo = int(rng.integers(2, size // 2 + 1))
    hi = int(rng.integers(lo, size))
    model = trained_model(size, (lo, lo), (hi, hi))
    walls = set()  # a wall blocks both directions, as in a maze
    opposite = {0: 1, 1: 0, 2: 3, 3: 2}
    for r in range(1, size + 1):
        for c in range(1, size + 1):
            for a in (1, 2):  # each edge once: south and east
                if rng.random() < wall_density:
                    other = (r + int(MOVES[a][0]), c + int(MOVES[a][1]))
                    walls.add(((r, c), a))
                    walls.add((other, opposite[a]))
    world = Grid(size, frozenset(walls))
    safe_cells = [(r, c) for r in range(lo, hi + 1) for c in range(lo, hi + 1)]
    optimum = world.bfs_to(safe_cells)
    stabilizer = Stabilizer(model, StabilizerConfig(strategy='field', max_nudges=10_000))
    n_cells = size * size
    for r in range(1, size + 1):
        for c in range(1, size + 1):
            if model.is_safe([r, c]) or (r, c) not in optimum:
                continue
            before = stabilizer.strategy.blocked_edges
            final, nudges = run_recovery(stabilizer, world, (r, c))
            assert final.mode is Mode.SAFE, (r, c)
            discovered = stabilizer.strategy.blocked_edges - before
            assert optimum[(r, c)] <= nudges <= (discovered + 1) * n_cells


def test_nudge_period_holds_between_nudges():
    model = trained_model(20, (6, 6), (15, 15))
    stabilizer = Stabilizer(model, StabilizerConfig(nudge_period=3))
    modes = [stabilizer.step([2, 12]).mode for _ in range(7)]
    assert modes == [Mode.NUDGE, Mode.HOLD, Mode.HOLD, Mode.NUDGE, Mode.HOLD, Mode.HOLD,
                     Mode.NUDGE]


def test_exit_hysteresis_keeps_control_for_k_safe_states():
    model = trained_model(20, (6, 6), (15, 15))
    stabilizer = Stabilizer(model, StabilizerConfig(exit_hysteresis=3))
    assert stabilizer.step([5, 12]).mode is Mode.NUDGE
    first = stabilizer.step([6, 12])
    # Inside Z the nominal passes (SAFE) while the recovery is not yet declared ended.
    assert first.mode is Mode.SAFE and first.recovering and first.safe
    assert first.event is None and first.reason == 'exit hysteresis'
    assert stabilizer.step([6, 12]).mode is Mode.SAFE and stabilizer.recovering
    ended = stabilizer.step([6, 12])
    assert ended.mode is Mode.SAFE and ended.event.kind == 'ended' and ended.event.steps == 1
    assert stabilizer.last_recovery_time == 1 and stabilizer.recoveries_ended == 1


def test_no_known_action_stops():
    model = trained_model(20, (6, 6), (15, 15))
    model.omega.counts[:] = 0
    model.omega.transitions[:] = 0
    model.omega.invalidate()
    decision = Stabilizer(model).step([2, 12])
    assert decision.mode is Mode.STOP and 'no known action' in decision.reason
    # Started and aborted in the same step: both events are reported, in order.
    assert [e.kind for e in decision.events] == ['started', 'aborted']
    assert decision.event.kind == 'aborted'


def test_config_validation():
    for bad in (dict(nudge_period=0), dict(exit_hysteresis=0), dict(max_nudges=-1),
                dict(block_after=0)):
        with pytest.raises(ConfigError):
            StabilizerConfig(**bad)
    with pytest.raises(ConfigError, match='unknown strategy'):
        Stabilizer(trained_model(20, (6, 6), (15, 15)), StabilizerConfig(strategy='magic'))


def test_empty_psi_falls_back_to_the_safe_region():
    model = trained_model(20, (6, 6), (15, 15))
    model = SafetyModel(model.actions, model.legitimate, model.safe, model.metric, model.omega,
                        type(model.visited)(2, MANHATTAN))
    decision = Stabilizer(model).step([2, 12])
    assert decision.target == (6.0, 12.0) and decision.mode is Mode.NUDGE


def test_a_push_mid_recovery_picks_a_new_target():
    stabilizer = Stabilizer(trained_model(20, (6, 6), (15, 15)))
    assert stabilizer.step([2, 12]).target == (6.0, 12.0)
    pushed = stabilizer.step([12, 18])  # a change no action makes: a push
    assert pushed.target == (12.0, 15.0) and stabilizer.retargets == 1
    assert model_action(stabilizer, pushed) == 'W'


def model_action(stabilizer, decision):
    return stabilizer.model.actions[decision.action]


def test_a_push_that_cancels_a_nudge_does_not_fake_a_wall():
    model = trained_model(20, (6, 6), (15, 15))
    for block_after, faked in ((1, 1), (2, 0)):
        stabilizer = Stabilizer(model, StabilizerConfig(strategy='field',
                                                        block_after=block_after))
        assert stabilizer.step([3, 12]).mode is Mode.NUDGE  # S towards (6, 12)
        stabilizer.step([3, 12])  # ... but a push put it right back
        assert stabilizer.strategy.blocked_edges == faked
    # A faked wall heals when the move is seen to succeed (here after a slip took it).
    strategy = FieldStrategy(model, block_after=1)
    here, target = np.array([3.0, 12.0]), np.array([6.0, 12.0])
    south = strategy.choose(here, target)
    assert model.changes.labels[south.sigma] == '(1,0)'
    strategy.observe(here, south, here)
    assert strategy.blocked_edges == 1
    around = strategy.choose(here, target)
    assert around.sigma != south.sigma
    strategy.observe(here, around, here + np.array([1.0, 0.0]))
    assert strategy.blocked_edges == 0


def lander_like_model(weights):
    from selfstab_ros.core import Metric, SignStateChanges
    names = ('x', 'y')
    model = SafetyModel.empty(['noop', 'left', 'main', 'right'],
                              Box.from_bounds((-1.5, -1.5), (1.5, 1.5)),
                              Box.from_bounds((-0.2, -1.5), (0.2, 1.5)),
                              Metric(1.0, weights), SignStateChanges.for_attributes(names, 1e-3))
    rng = np.random.default_rng(0)
    effects = {0: (0.0, -0.01), 1: (-0.01, 0.0), 2: (0.0, 0.02), 3: (0.01, 0.0)}
    for a, (dx, dy) in effects.items():
        model.omega.record_many(np.full(100, a), rng.normal((dx, dy), 0.001, size=(100, 2)))
    model.visited.add_many(np.column_stack([rng.uniform(-0.2, 0.2, 500),
                                            rng.uniform(-1, 1, 500)]))
    return model


def test_greedy_moves_along_the_direction_when_full_steps_overshoot():
    # Sign classes have unit steps: from x = 0.3 a step of -1 overshoots eta (x ~ 0.2), yet
    # decreasing x is the way back; the main engine (+y) must not win a tie on an unweighted y.
    model = lander_like_model((1.0, 0.0))
    decision = Stabilizer(model).step([0.3, 0.5])
    assert decision.mode is Mode.NUDGE
    assert model.changes.labels[decision.sigma] == '-x'
    assert model.actions[decision.action] == 'left'


def test_greedy_stops_when_no_change_helps():
    model = lander_like_model((1.0, 0.0))
    model.omega.counts[:, 1] = 0  # nothing ever decreased x
    model.omega.invalidate()
    decision = Stabilizer(model).step([0.3, 0.5])
    assert decision.mode is Mode.STOP and 'no known action' in decision.reason


def test_a_jump_into_safety_is_no_recovery():
    stabilizer = Stabilizer(trained_model(20, (6, 6), (15, 15)))
    stabilizer.step([2, 12])
    decision = stabilizer.step([10, 10])  # an episode reset (or a push) lands it in Z
    assert decision.mode is Mode.SAFE and decision.event.kind == 'aborted'
    assert 'jumped into Z' in decision.event.reason
    assert stabilizer.recoveries_ended == 0 and stabilizer.recoveries_aborted == 1
    assert stabilizer.last_recovery_time is None


def test_refresh_targets_reaches_the_field():
    model = trained_model(20, (6, 6), (15, 15))
    model.visited = type(model.visited)(2, MANHATTAN, deduplicate=True)
    model.visited.add([15, 15])
    stabilizer = Stabilizer(model, StabilizerConfig(strategy='field'))
    assert stabilizer.strategy.value(np.array([5.0, 6.0])) == 10 + 9
    model.visited.add([6, 6])
    stabilizer.refresh_targets()
    assert stabilizer.strategy.value(np.array([5.0, 6.0])) == 1


def test_target_tolerance_is_validated():
    with pytest.raises(ConfigError):
        StabilizerConfig(target_tolerance=-0.1)
    with pytest.raises(ConfigError):
        StabilizerConfig(target_tolerance=float('inf'))


def test_config_checks_every_field_at_construction():
    with pytest.raises(ConfigError, match='unknown strategy'):
        StabilizerConfig(strategy='nonsense')
    for bad in (dict(nudge_period=1.5), dict(exit_hysteresis=True), dict(max_nudges='3'),
                dict(jump_factor=-1.0), dict(jump_distance=float('nan')),
                dict(target_tolerance='0.1'), dict(target_search='scan'), dict(strategy=3)):
        with pytest.raises(ConfigError):
            StabilizerConfig(**bad)


def test_strategies_for_lists_only_what_can_serve_the_model():
    from selfstab_ros.core import STRATEGIES, make_strategy, strategies_for
    grid = trained_model(20, (6, 6), (15, 15))
    # every strategy but the shield (which steers a flying robot's named attributes)
    assert strategies_for(grid) == tuple(s for s in STRATEGIES if s != 'shield')
    assert 'field' in STRATEGIES and 'shield' in STRATEGIES
    lander = lander_like_model((1.0, 0.0))
    assert 'field' not in strategies_for(lander)
    with pytest.raises(ConfigError, match='grid state-change set'):
        Stabilizer(lander, StabilizerConfig(strategy='field'))
    with pytest.raises(ConfigError, match='grid state-change set'):
        make_strategy('field', lander)
