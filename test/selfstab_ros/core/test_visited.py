import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from selfstab_ros.core import EUCLIDEAN, MANHATTAN, InvalidInputError, Metric, VisitedStates

coords = st.floats(-100, 100, allow_nan=False, width=32)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 300), st.just(3)), elements=coords),
       arrays(np.float64, (3,), elements=coords),
       st.sampled_from([MANHATTAN, EUCLIDEAN, Metric(1.0, (1.0, 0.0, 3.0))]))
def test_index_agrees_with_linear_scan(points, query, metric):
    visited = VisitedStates(3, metric)
    visited.add_many(points)
    _, d_index = visited.nearest(query)
    _, d_linear = visited.nearest_linear(query)
    assert d_index == pytest.approx(d_linear, rel=1e-9, abs=1e-9)


def test_growth_across_rebuilds_stays_exact():
    rng = np.random.default_rng(1)
    visited = VisitedStates(8, MANHATTAN)
    for _ in range(20):
        visited.add_many(rng.normal(size=(700, 8)))
        q = rng.normal(size=8)
        assert visited.nearest(q)[1] == pytest.approx(visited.nearest_linear(q)[1])
    assert len(visited) == 14000
    for _ in range(10):  # single additions go to the scanned tail
        point = rng.normal(size=8) * 10
        visited.add(point)
        np.testing.assert_array_equal(visited.nearest(point)[0], point)


def test_deduplication_and_read_only_view():
    visited = VisitedStates(2, MANHATTAN, deduplicate=True)
    assert visited.add([1, 2]) and not visited.add([1, 2])
    assert visited.add_many([[1, 2], [3, 4], [3, 4]]) == 1
    assert len(visited) == 2
    with pytest.raises(ValueError):
        visited.states[0, 0] = 5.0


def test_errors():
    visited = VisitedStates(2, MANHATTAN)
    with pytest.raises(InvalidInputError, match='empty'):
        visited.nearest([0, 0])
    with pytest.raises(InvalidInputError):
        visited.add([0, np.inf])
    with pytest.raises(InvalidInputError):
        visited.add([0, 1, 2])


def test_tolerance_bounds_the_approximate_nearest_distance():
    rng = np.random.default_rng(3)
    visited = VisitedStates(8, MANHATTAN)
    visited.add_many(rng.uniform(-1, 1, size=(20000, 8)))
    visited.rebuild()
    for q in rng.uniform(-2, 2, size=(50, 8)):
        exact = visited.nearest(q)[1]
        approx = visited.nearest(q, tolerance=0.5)[1]
        assert exact <= approx <= 1.5 * exact + 1e-12
