import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from selfstab_ros.core import (
    EUCLIDEAN,
    MANHATTAN,
    ConfigError,
    InvalidInputError,
    Metric,
    VisitedStates,
)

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


def test_cell_size_keeps_one_state_per_cell():
    visited = VisitedStates(2, EUCLIDEAN, cell_size=(0.5, 1.0))
    assert visited.add([0.1, 0.1]) and not visited.add([0.4, 0.9])
    assert visited.add([0.6, 0.1]) and visited.add([0.1, -0.1])
    assert len(visited) == 3 and visited.seen == 3
    with pytest.raises(ConfigError):
        VisitedStates(2, EUCLIDEAN, cell_size=0.0)
    with pytest.raises(ConfigError):
        VisitedStates(2, EUCLIDEAN, cell_size=(1.0, 2.0, 3.0))
    with pytest.raises(ConfigError):
        VisitedStates(2, EUCLIDEAN, capacity=-1)


def test_capacity_is_a_seeded_uniform_reservoir():
    rng = np.random.default_rng(5)
    points = rng.normal(size=(5000, 3))
    runs = []
    for _ in range(2):
        visited = VisitedStates(3, MANHATTAN, capacity=300, seed=9)
        for chunk in np.array_split(points, 37):
            visited.add_many(chunk)
        runs.append(visited.states.copy())
        assert len(visited) == 300 and visited.seen == 5000
    np.testing.assert_array_equal(*runs)  # same seed, same stream: same set
    kept = {row.tobytes() for row in runs[0]}
    index = np.array([i for i, row in enumerate(points) if row.tobytes() in kept])
    # Uniform over the stream: the kept indices spread over all of it (mean ~2500).
    assert 2000 < index.mean() < 3000 and index.min() < 500 and index.max() > 4500


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 200), st.integers(0, 2**16), st.sampled_from([None, 0.3]))
def test_bounded_sets_answer_exactly_after_overwrites(capacity, seed, cell):
    rng = np.random.default_rng(seed)
    visited = VisitedStates(2, MANHATTAN, capacity=capacity, cell_size=cell, seed=seed)
    for _ in range(8):
        visited.add_many(rng.uniform(-5, 5, size=(int(rng.integers(1, 400)), 2)))
        visited.rebuild() if rng.random() < 0.3 else None
        q = rng.uniform(-6, 6, 2)
        assert visited.nearest(q)[1] == pytest.approx(visited.nearest_linear(q)[1])
        assert len(visited) <= capacity
        if cell is not None:
            cells = np.floor(visited.states / cell)
            assert len(np.unique(cells, axis=0)) == len(visited)


def test_merging_capped_sets_samples_the_union_by_weight():
    rng = np.random.default_rng(2)
    a = VisitedStates(1, MANHATTAN, capacity=200, seed=1)
    b = VisitedStates(1, MANHATTAN, capacity=200, seed=2)
    a.add_many(rng.uniform(0, 1, size=(1000, 1)))  # stream A: 1000 states in [0, 1)
    b.add_many(rng.uniform(2, 3, size=(3000, 1)))  # stream B: 3000 states in [2, 3)
    kept = a.merge(b)
    assert len(a) == 200 and a.seen == 4000
    share_b = float(np.mean(a.states[:, 0] >= 2))
    assert kept == int(np.sum(a.states[:, 0] >= 2))
    assert 0.65 < share_b < 0.85  # B offered 3/4 of all states
    q = np.array([2.5])
    assert a.nearest(q)[1] == pytest.approx(a.nearest_linear(q)[1])


def test_merging_keyed_sets_counts_only_new_cells():
    a = VisitedStates(2, MANHATTAN, cell_size=1.0)
    b = VisitedStates(2, MANHATTAN, cell_size=1.0)
    a.add_many([[0.1, 0.1], [1.5, 0.2]])
    b.add_many([[0.7, 0.4], [3.2, 3.3], [3.9, 3.1]])
    assert a.merge(b) == 1 and len(a) == 3 and a.seen == 3
    with pytest.raises(ConfigError):
        a.merge(VisitedStates(3, MANHATTAN))
