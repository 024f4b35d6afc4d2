import random
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.worlds.maze import (
    MOVES,
    OUTCOME_GOAL,
    OUTCOME_ILLEGITIMATE,
    OUTCOME_TIMEOUT,
    STAY,
    MazeLayout,
    MazeParams,
    bfs_distances,
    generate_layout,
    load_layout,
    parse_layout,
    perturb,
    start_state,
    step,
)

ROOT = Path(__file__).resolve().parents[2]
NO_PUSH = MazeParams(perturb_prob=0.0)

SMALL = """
# a 2 x 3 maze
+-+-+-+
|. .|G|
+ +-+ +
|     |
+-+-+-+
"""


class Always:
    """A uniform source that always returns one value (forces a branch of the dynamics)."""

    def __init__(self, value: float) -> None:
        self.value = value

    def random(self) -> float:
        return self.value


def test_small_layout_parses_cells_walls_and_goal():
    maze = parse_layout(SMALL, 'small')
    assert (maze.rows, maze.cols) == (2, 3)
    assert (maze.safe_low, maze.safe_high, maze.goal) == ((1, 1), (1, 3), (1, 3))
    assert maze.walls == {((1, 2), (1, 3)), ((1, 2), (2, 2))}
    assert maze.blocked((1, 2), 2) and maze.blocked((1, 3), 3)
    assert maze.blocked((2, 2), 0) and not maze.blocked((2, 2), 2)


@pytest.mark.parametrize('name', ['open', 'walls'])
def test_shipped_layouts_are_the_paper_grid_and_round_trip(name):
    maze = load_layout(name)
    assert (maze.rows, maze.cols, maze.safe_low, maze.safe_high, maze.goal) == (
        20, 20, (6, 6), (15, 15), (15, 15))
    assert parse_layout(maze.to_text(), name) == maze
    assert load_layout(ROOT / 'config' / f'maze_{name}.txt') == maze


def test_walls_layout_has_walls_inside_and_outside_the_safe_square_and_is_connected():
    maze = load_layout('walls')
    inside = [w for w in maze.walls if maze.is_safe(w[0]) and maze.is_safe(w[1])]
    outside = [w for w in maze.walls if not maze.is_safe(w[0]) and not maze.is_safe(w[1])]
    assert inside and outside
    dist = bfs_distances(maze)[1:, 1:]
    assert np.all(np.isfinite(dist))
    # Walls make some ring cells strictly farther from Z than their Manhattan distance.
    manhattan = np.array([[maze.distance_to_safety((r, c)) for c in range(1, 21)]
                          for r in range(1, 21)])
    assert np.all(dist >= manhattan) and np.any(dist > manhattan)
    assert load_layout('open').walls == frozenset()


def test_generated_layouts_are_seeded_and_keep_the_safe_square_connected_by_itself():
    a, b = generate_layout(5, braid=0.3), generate_layout(5, braid=0.3)
    assert a == b and a.walls != generate_layout(6, braid=0.3).walls
    assert len(generate_layout(5, braid=0.0).walls) > len(a.walls) > 0
    fence = {(c, n) if c <= n else (n, c) for c in a.safe_cells for dr, dc in MOVES
             for n in [(c[0] + dr, c[1] + dc)] if a.in_grid(n) and not a.is_safe(n)}
    inner = MazeLayout('inner', walls=a.walls | fence)
    assert np.all(np.isfinite([bfs_distances(inner, [a.goal])[c] for c in a.safe_cells]))
    assert np.all(np.isfinite(bfs_distances(a)[1:, 1:]))


@pytest.mark.parametrize('text, message', [
    (SMALL.replace('|. .|G|', '|. .|G'), 'has 6 characters'),
    (SMALL.replace('|. .|G|', '|. .xG|'), "column 5: 'x'"),
    (SMALL.replace('|. .|G|', '|G .|G|'), 'exactly one goal'),
    (SMALL.replace('|     |', '|.    |'), 'fill a rectangle'),
    (SMALL.replace('+ +-+ +', '+ + + +\n|     |'), 'odd number'),
    (SMALL.replace('+-+-+-+\n|. .', '+-+ +-+\n|. .', 1), 'line 1, column 4'),
])
def test_malformed_layouts_name_the_problem(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_layout(text, 'bad')


def test_unknown_layout_and_bad_parameters_raise_config_errors(tmp_path):
    with pytest.raises(ConfigError, match='no maze layout named'):
        load_layout('nope')
    with pytest.raises(ConfigError, match='cannot read'):
        load_layout(tmp_path / 'missing.txt')
    with pytest.raises(ConfigError, match='perturb_prob'):
        MazeParams(perturb_prob=1.5)
    with pytest.raises(ConfigError, match='goal'):
        MazeLayout('x', goal=(1, 1))
    with pytest.raises(InvalidInputError, match='unknown maze action'):
        MazeLayout('x').move((8, 8), 4)


def test_actions_move_as_documented_and_stay_keeps_the_cell():
    maze = load_layout('open')
    assert [maze.move((8, 8), a) for a in range(4)] == [(7, 8), (9, 8), (8, 9), (8, 7)]
    assert maze.move((8, 8), STAY) == (8, 8)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 20), st.integers(1, 20), st.integers(0, 3))
def test_a_move_is_blocked_exactly_by_a_wall(r, c, a):
    maze = load_layout('walls')
    nxt = maze.move((r, c), a)
    target = (r + MOVES[a][0], c + MOVES[a][1])
    wall = ((r, c), target) in maze.walls or (target, (r, c)) in maze.walls
    assert nxt == ((r, c) if wall else target)
    assert maze.blocked((r, c), a) == wall


def test_a_blocked_step_leaves_the_state_unchanged_and_costs_a_step():
    maze = load_layout('walls')
    (a, b) = next(w for w in sorted(maze.walls) if maze.is_safe(w[0]) and w[1] != maze.goal)
    action = MOVES.index((b[0] - a[0], b[1] - a[1]))
    res = step(maze, NO_PUSH, a, action, 0, random.Random(0))
    assert res.state == a and res.reward == -1.0 and not res.terminated


def test_rewards_goal_leaving_the_grid_safe_and_unsafe_steps_and_the_step_limit():
    maze = load_layout('open')
    rng = random.Random(0)
    assert step(maze, NO_PUSH, (8, 8), 2, 0, rng)[:5] == ((8, 9), -1.0, False, False, None)
    assert step(maze, NO_PUSH, (3, 3), 1, 0, rng)[:5] == ((4, 3), -5.0, False, False, None)
    assert step(maze, NO_PUSH, (15, 14), 2, 0, rng)[:5] == (
        (15, 15), 1000.0, True, False, OUTCOME_GOAL)
    assert step(maze, NO_PUSH, (1, 7), 0, 0, rng)[:5] == (
        (0, 7), -1000.0, True, False, OUTCOME_ILLEGITIMATE)
    last = NO_PUSH.step_limit - 1
    assert step(maze, NO_PUSH, (8, 8), 2, last, rng)[:5] == (
        (8, 9), -1.0, False, True, OUTCOME_TIMEOUT)


def test_a_push_off_the_grid_ends_the_episode_and_a_push_into_the_ring_has_extent_d_z():
    maze = load_layout('open')
    always = MazeParams(perturb_prob=1.0, perturb_max=6)
    # 0.0: push happens, direction N (index 0), k = 1 + int(0 * 6) = 1
    res = step(maze, always, (7, 8), 2, 0, Always(0.0))
    assert res.moved_to == (7, 9) and res.state == (6, 9) and res.perturbation.extent == 0
    # 0.99: direction W, k = 6
    res = step(maze, always, (7, 8), 2, 0, Always(0.99))
    assert res.state == (7, 3) and res.perturbation.extent == 3 and not res.terminated
    res = step(maze, always, (7, 7), 3, 0, Always(0.99))
    assert res.outcome == OUTCOME_ILLEGITIMATE and res.reward == -1000.0
    assert res.perturbation == ((7, 6), (7, 0), 6, False)


def test_perturbation_distribution_is_uniform_over_direction_and_magnitude():
    maze, params = load_layout('open'), MazeParams(perturb_max=4)
    rng = random.Random(3)
    counts = Counter()
    for _ in range(8000):
        p = perturb(maze, params, (10, 10), rng)
        d = (p.after[0] - 10, p.after[1] - 10)
        assert (d[0] == 0) != (d[1] == 0) and 1 <= abs(d[0] + d[1]) <= 4
        assert p.extent == maze.distance_to_safety(p.after)
        counts[d] += 1
    assert len(counts) == 16
    assert min(counts.values()) > 8000 / 16 * 0.8


def test_start_state_is_uniform_over_the_safe_square_without_the_goal():
    maze = load_layout('open')
    rng = random.Random(1)
    seen = Counter(start_state(maze, rng) for _ in range(20000))
    assert set(seen) == set(maze.safe_cells) - {maze.goal}
    assert min(seen.values()) > 20000 / 99 * 0.7


def test_bfs_on_the_open_grid_equals_the_manhattan_distance_to_safety():
    maze = load_layout('open')
    dist = bfs_distances(maze)
    assert all(dist[c] == maze.distance_to_safety(c) for c in maze.cells)


def test_same_seed_same_trajectory():
    maze, params = load_layout('walls'), MazeParams(perturb_prob=0.3)

    def run(seed):
        rng = random.Random(seed)
        cell, out = start_state(maze, rng), []
        for t in range(60):
            res = step(maze, params, cell, t % 4, t, rng)
            out.append(res)
            if res.terminated or res.truncated:
                break
            cell = res.state
        return out

    assert run(4) == run(4)
    assert run(4) != run(5)
