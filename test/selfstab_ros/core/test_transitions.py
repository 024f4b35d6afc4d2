import numpy as np
import pytest

from selfstab_ros.core.errors import InvalidInputError
from selfstab_ros.core.transitions import TransitionStore


def _stream(n, dim=3, seed=1):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, dim))
    a = rng.integers(0, 4, size=n)
    return s, a, s + rng.normal(scale=0.1, size=(n, dim))


def test_keeps_everything_below_capacity_in_order():
    s, a, s2 = _stream(50)
    store = TransitionStore(3, 4, capacity=100)
    store.add_many(s, a, s2)
    assert len(store) == 50 and store.seen == 50
    np.testing.assert_array_equal(store.states, s)
    np.testing.assert_array_equal(store.actions, a)
    np.testing.assert_allclose(store.deltas, s2 - s)


def test_reservoir_is_bounded_uniform_and_deterministic():
    s, a, s2 = _stream(20_000)
    one = TransitionStore(3, 4, capacity=1000, seed=7)
    two = TransitionStore(3, 4, capacity=1000, seed=7)
    one.add_many(s, a, s2)
    two.add_many(s, a, s2)
    assert len(one) == 1000 and one.seen == 20_000
    np.testing.assert_array_equal(one.states, two.states)
    # Uniform over the stream: the kept rows' positions average about the middle.
    index = {row.tobytes(): i for i, row in enumerate(s)}
    positions = np.array([index[row.tobytes()] for row in one.states])
    assert abs(positions.mean() - 10_000) < 1_000


def test_merge_is_exact_concatenation_while_it_fits():
    s, a, s2 = _stream(60)
    serial = TransitionStore(3, 4, capacity=100)
    serial.add_many(s, a, s2)
    left, right = TransitionStore(3, 4, capacity=100), TransitionStore(3, 4, capacity=100)
    left.add_many(s[:25], a[:25], s2[:25])
    right.add_many(s[25:], a[25:], s2[25:])
    left.merge(right)
    np.testing.assert_array_equal(left.states, serial.states)
    np.testing.assert_array_equal(left.actions, serial.actions)
    assert left.seen == 60


def test_merge_past_capacity_stays_bounded():
    s, a, s2 = _stream(300)
    left, right = TransitionStore(3, 4, capacity=100), TransitionStore(3, 4, capacity=100)
    left.add_many(s[:150], a[:150], s2[:150])
    right.add_many(s[150:], a[150:], s2[150:])
    left.merge(right)
    assert len(left) == 100 and left.seen == 300


def test_round_trip_and_validation():
    s, a, s2 = _stream(10)
    store = TransitionStore(3, 4, capacity=20, seed=3)
    store.add_many(s, a, s2)
    back = TransitionStore.from_arrays(3, 4, store.header(), store.to_arrays())
    np.testing.assert_array_equal(back.next_states, store.next_states)
    assert back.seen == 10 and back.capacity == 20
    bad = store.to_arrays()
    bad['transition_actions'] = bad['transition_actions'] + 10
    with pytest.raises(InvalidInputError):
        TransitionStore.from_arrays(3, 4, store.header(), bad)
    with pytest.raises(InvalidInputError):
        store.add(s[0], 9, s2[0])
    with pytest.raises(InvalidInputError):
        store.add([np.nan, 0, 0], 0, s2[0])
