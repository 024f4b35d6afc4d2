import math

import numpy as np
import pytest

from selfstab_ros.core import (
    EUCLIDEAN,
    MANHATTAN,
    Box,
    CellSet,
    ConfigError,
    InvalidInputError,
    Metric,
    region_from_dict,
)


def test_metric_distances():
    a, b = np.array([0.0, 0.0]), np.array([3.0, -4.0])
    assert MANHATTAN.distance(a, b) == 7.0
    assert EUCLIDEAN.distance(a, b) == 5.0
    assert Metric.named('chebyshev').distance(a, b) == 4.0
    weighted = Metric.named('manhattan', weights=[2.0, 0.5])
    assert weighted.distance(a, b) == 2 * 3 + 0.5 * 4
    np.testing.assert_allclose(MANHATTAN.distances(np.array([[1.0, 1.0], [3.0, -4.0]]), b),
                               [7.0, 0.0])


@pytest.mark.parametrize('bad', [dict(p=3.0), dict(weights=(1.0, -1.0)),
                                 dict(weights=(math.nan,))])
def test_metric_rejects_bad_config(bad):
    with pytest.raises(ConfigError):
        Metric(**bad)


def test_metric_named_and_dict_round_trip():
    with pytest.raises(ConfigError, match='unknown metric'):
        Metric.named('taxicab')
    m = Metric.named('euclidean', [1.0, 2.0])
    assert Metric.from_dict(m.to_dict()) == m


def test_box_membership_and_distance_to_safety():
    safe = Box.from_bounds((6, 6), (15, 15))
    assert safe.contains(np.array([6.0, 15.0]))
    assert not safe.contains(np.array([5.0, 10.0]))
    # The paper's worked example: (2,12) is 4 cells from (6,12).
    assert safe.distance(np.array([2.0, 12.0]), MANHATTAN) == 4.0
    np.testing.assert_array_equal(safe.nearest(np.array([2.0, 12.0]), MANHATTAN), [6.0, 12.0])
    assert safe.distance(np.array([2.0, 2.0]), MANHATTAN) == 8.0
    assert safe.distance(np.array([2.0, 2.0]), EUCLIDEAN) == pytest.approx(math.sqrt(32))
    assert safe.distance(np.array([10.0, 10.0]), MANHATTAN) == 0.0
    np.testing.assert_array_equal(
        safe.contains_many(np.array([[6.0, 6.0], [16.0, 6.0], [10.0, 10.0]])),
        [True, False, True])


def test_box_with_infinite_bounds_constrains_one_attribute():
    lam = 0.2
    box = Box.from_bounds((-lam, -math.inf, -math.inf), (lam, math.inf, math.inf))
    assert box.contains(np.array([0.1, 1e9, -1e9]))
    assert box.distance(np.array([0.5, 3.0, 3.0]), MANHATTAN) == pytest.approx(0.3)
    assert not box.bounded
    again = region_from_dict(box.to_dict())
    assert again == box


@pytest.mark.parametrize('low, high', [((0, 0), (1,)), ((2,), (1,)), ((), ()),
                                       ((math.nan,), (1,))])
def test_box_rejects_bad_bounds(low, high):
    with pytest.raises(ConfigError):
        Box.from_bounds(low, high)


@pytest.mark.parametrize('state', [[1.0], [1.0, 2.0, 3.0], [math.nan, 1.0], [math.inf, 0.0],
                                   ['a', 'b']])
def test_regions_reject_malformed_states(state):
    with pytest.raises(InvalidInputError):
        Box.from_bounds((0, 0), (1, 1)).contains(state)


def test_cell_set():
    cells = CellSet.from_cells([(1, 1), (1, 2), (5, 5)])
    assert cells.contains(np.array([1.0, 2.0]))
    assert not cells.contains(np.array([1.5, 2.0]))
    assert not cells.contains(np.array([2.0, 2.0]))
    assert cells.distance(np.array([3.0, 5.0]), MANHATTAN) == 2.0
    np.testing.assert_array_equal(cells.nearest(np.array([4.0, 4.0]), MANHATTAN), [5.0, 5.0])
    assert region_from_dict(cells.to_dict()) == cells
    with pytest.raises(ConfigError):
        CellSet.from_cells([])
    with pytest.raises(ConfigError):
        CellSet.from_cells([(1.5, 2)])


def test_region_from_dict_errors():
    with pytest.raises(ConfigError, match='unknown region type'):
        region_from_dict({'type': 'sphere'})
    with pytest.raises(ConfigError, match='malformed'):
        region_from_dict({'type': 'box', 'low': [0]})


def test_the_safe_steps_list_based_region_test_agrees_with_contains():
    from selfstab_ros.core.stabilizer import membership, membership_of_both
    rng = np.random.default_rng(5)
    for _ in range(200):
        dim = int(rng.integers(1, 9))
        low = rng.uniform(-2, 0, dim)
        high = rng.uniform(0, 2, dim)
        low[rng.random(dim) < 0.2] = -np.inf
        high[rng.random(dim) < 0.2] = np.inf
        outer = Box(low - 1.0, high + 1.0)
        box = Box(low, high)
        inside, both = membership(box), membership_of_both(outer, box)
        for _ in range(20):
            s = rng.uniform(-3, 3, dim)
            if rng.random() < 0.3:  # on a bound exactly
                j = int(rng.integers(dim))
                s[j] = low[j] if np.isfinite(low[j]) else high[j]
            s = np.where(np.isfinite(s), s, 0.0)
            assert inside(s.tolist(), s) == box.contains(s)
            assert both(s.tolist(), s) == (outer.contains(s) and box.contains(s))
