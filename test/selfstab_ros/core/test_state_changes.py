import math

import numpy as np
import pytest

from selfstab_ros.core import (
    ConfigError,
    GridStateChanges,
    InvalidInputError,
    SignStateChanges,
    state_changes_from_dict,
)


def test_paper_maze_sigma():
    sigma = GridStateChanges.unit_moves(2)
    assert sigma.labels == ('(1,0)', '(-1,0)', '(0,1)', '(0,-1)', '(0,0)')
    assert sigma.classify(np.array([1.0, 0.0])) == (0,)
    assert sigma.classify(np.array([0.0, -1.0])) == (3,)
    assert sigma.classify(np.array([0.0, 0.0])) == (4,)
    assert sigma.classify(np.array([2.0, 0.0])) == ()  # a push, not an action's change
    assert sigma.classify(np.array([0.5, 0.0])) == ()
    labels = sigma.classify_many(np.array([[1.0, 0.0], [3.0, 3.0], [0.0, 1.0]]))
    np.testing.assert_array_equal(labels.sum(axis=1), [1, 0, 1])
    assert not sigma.multi_label


def test_grid_sigma_rejects_repeats_and_non_integers():
    with pytest.raises(ConfigError):
        GridStateChanges(((1, 0), (1, 0)))
    with pytest.raises(ConfigError):
        GridStateChanges(((0.5, 0),))


def test_sign_classes_of_the_lander():
    names = ('x', 'y', 'vx', 'vy', 'angle', 'angular_velocity', 'leg1', 'leg2')
    sigma = SignStateChanges.for_attributes(names, dead_band=1e-3)
    assert len(sigma.labels) == 2 * 8 + 1
    assert sigma.labels[:4] == ('+x', '-x', '+y', '-y')
    delta = np.array([0.01, -0.02, 0.0005, 0.0, 0.0, 0.0, 0.0, 0.0])
    labels = sigma.classify(delta)
    assert labels == (0, 3)  # +x, -y; vx inside the dead band
    assert sigma.classify(np.zeros(8)) == (16,)
    assert sigma.multi_label
    np.testing.assert_array_equal(sigma.vectors[2], [0, 1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(sigma.vectors[3], [0, -1, 0, 0, 0, 0, 0, 0])


def test_state_change_dict_round_trip_and_errors():
    for sigma in (GridStateChanges.unit_moves(3),
                  SignStateChanges.for_attributes(['a', 'b'], [0.1, 0.2], step=[1.0, 2.0])):
        again = state_changes_from_dict(sigma.to_dict())
        assert again.to_dict() == sigma.to_dict()
        np.testing.assert_array_equal(again.vectors, sigma.vectors)
    with pytest.raises(ConfigError):
        state_changes_from_dict({'type': 'fourier'})
    with pytest.raises(ConfigError):
        SignStateChanges.for_attributes(['a'], dead_band=-1.0)


def test_classify_rejects_bad_deltas():
    sigma = GridStateChanges.unit_moves(2)
    with pytest.raises(InvalidInputError):
        sigma.classify(np.array([math.nan, 0.0]))
    with pytest.raises(InvalidInputError):
        sigma.classify(np.array([1.0, 0.0, 0.0]))
