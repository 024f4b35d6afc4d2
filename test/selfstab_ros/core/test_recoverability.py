import numpy as np
import pytest

from selfstab_ros.core import MANHATTAN, Box, ConfigError, GridStateChanges, SafetyModel
from selfstab_ros.core.recoverability import action_to_sigma, check_grid
from selfstab_ros.worlds import maze

MOVES = np.array(maze.MOVES, dtype=float)


def model(actions_seen='NSEW', size=10, safe=((4, 4), (7, 7))):
    m = SafetyModel.empty('NSEW', Box.from_bounds((1, 1), (size, size)),
                          Box.from_bounds(*safe), MANHATTAN, GridStateChanges.unit_moves(2))
    for a, name in enumerate('NSEW'):
        if name in actions_seen:
            m.omega.record_many(np.full(10, a), np.repeat(MOVES[a:a + 1], 10, axis=0))
    m.visited.add_many(np.array([(r, c) for r in range(4, 8) for c in range(4, 8)], float))
    return m


def test_open_grid_holds():
    report = check_grid(model())
    assert report.holds and report.unsafe_states == 100 - 16 == report.recoverable
    assert report.max_steps == 6  # corner (1,1) to (4,4)
    assert 'HOLDS' in report.to_text()


def test_missing_move_makes_a_side_unrecoverable():
    report = check_grid(model(actions_seen='SEW'))  # never learned to go north
    assert not report.holds
    # Every cell below the safe square (rows 8..10) needs N.
    assert set(report.unrecoverable) == {(r, c) for r in range(8, 11) for c in range(1, 11)}
    assert 'FAILS' in report.to_text()


def test_known_walls_enclose_a_pocket():
    m = model()
    sigma_of = action_to_sigma(m)
    pocket = (1, 1)  # walls on its two inner sides; the outer sides leave the grid
    blocked = [(pocket, sigma_of[1]), (pocket, sigma_of[2]),
               ((2, 1), sigma_of[0]), ((1, 2), sigma_of[3])]
    report = check_grid(m, blocked)
    assert report.unrecoverable == ((1, 1),)


def test_continuous_models_are_refused():
    from selfstab_ros.core import SignStateChanges
    m = SafetyModel.empty(['a'], Box.from_bounds((0,), (1,)), Box.from_bounds((0,), (0.5,)),
                          MANHATTAN, SignStateChanges.for_attributes(['x']))
    with pytest.raises(ConfigError, match='grid'):
        check_grid(m)
