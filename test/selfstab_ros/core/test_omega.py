import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfstab_ros.core import (
    ConfigError,
    GridStateChanges,
    InvalidInputError,
    Omega,
    SignStateChanges,
)
from selfstab_ros.core.omega import wilson_lower_bound
from selfstab_ros.worlds import maze

MOVES = dict(zip(maze.ACTIONS, maze.MOVES))  # {'N': (-1, 0), ...}


def paper_table_1() -> Omega:
    """Omega filled with the counts of the paper's Table 1."""
    omega = Omega('NSEW', GridStateChanges.unit_moves(2))
    table = {'N': (0, 6972, 0, 0, 288), 'S': (8332, 0, 0, 0, 212),
             'E': (0, 0, 9146, 0, 201), 'W': (0, 0, 0, 7718, 196)}
    vectors = omega.changes.vectors
    for a, name in enumerate('NSEW'):
        for j, count in enumerate(table[name]):
            if count:
                omega.record_many(np.full(count, a), np.repeat(vectors[j:j + 1], count, axis=0))
    return omega


def test_paper_table_1_probabilities():
    omega = paper_table_1()
    # Paper: P((-1,0) | N) = 0.97 and the action for (1,0) is S with P = 0.97.
    assert omega.probability(1, 'N') == pytest.approx(6972 / 7260)
    assert round(omega.probability(1, 'N'), 2) == 0.96
    choice = omega.find_action(0)
    assert choice is not None and omega.actions[choice.action] == 'S'
    assert choice.probability == pytest.approx(8332 / 8544)
    assert 0.96 < choice.confidence < choice.probability
    assert choice.evidence == 8544
    assert omega.table().splitlines()[2] == '| N | 0 | 6972 | 0 | 0 | 288 |'


def test_find_action_ties_are_deterministic():
    omega = Omega('AB', GridStateChanges.unit_moves(1))  # classes (1,), (-1,), (0,)
    omega.record('A', np.array([1.0]))
    omega.record('B', np.array([1.0]))
    omega.record('B', np.array([1.0]))
    # Equal probability 1.0: more evidence wins.
    assert omega.find_action(0).action == 1
    omega.record('A', np.array([1.0]))
    # Equal probability and evidence: the lower index wins.
    assert omega.find_action(0).action == 0
    assert omega.find_action(0, exclude=[0]).action == 1
    assert omega.find_action(1) is None  # nothing ever produced (-1,)


def test_unclassified_changes_are_counted_not_guessed():
    omega = Omega('NSEW', GridStateChanges.unit_moves(2))
    assert omega.record('N', np.array([-3.0, 0.0])) == ()
    assert omega.unclassified == 1
    assert omega.transitions[0] == 1 and omega.counts.sum() == 0


def test_multi_label_probabilities():
    omega = Omega(['noop', 'main'], SignStateChanges.for_attributes(['x', 'vy'], 0.0))
    omega.record('main', np.array([0.1, 0.5]))
    omega.record('main', np.array([-0.1, 0.5]))
    assert omega.probability(2, 'main') == 1.0  # +vy in both transitions
    assert omega.probability(0, 'main') == 0.5
    np.testing.assert_allclose(omega.mean_change('main'), [0.0, 0.5])
    assert omega.mean_change('noop') is None


def test_bad_input_is_rejected():
    omega = Omega('NSEW', GridStateChanges.unit_moves(2))
    with pytest.raises(InvalidInputError, match='unknown action'):
        omega.record('U', np.array([1.0, 0.0]))
    with pytest.raises(InvalidInputError):
        omega.record(7, np.array([1.0, 0.0]))
    with pytest.raises(InvalidInputError):
        omega.record('N', np.array([np.nan, 0.0]))
    with pytest.raises(InvalidInputError):
        omega.find_action(9)
    with pytest.raises(ConfigError):
        Omega(['a', 'a'], GridStateChanges.unit_moves(2))


def test_merge_adds_runs_and_refuses_mismatches():
    a, b = paper_table_1(), paper_table_1()
    merged = a.merge(b)
    np.testing.assert_array_equal(merged.counts, 2 * a.counts)
    assert merged == a.merge(b) and merged != a
    with pytest.raises(ConfigError):
        a.merge(Omega('NSEW', GridStateChanges.unit_moves(3)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from('NSEW'), st.integers(-2, 2), st.integers(-2, 2)),
                max_size=200))
def test_count_invariants(transitions):
    omega = Omega('NSEW', GridStateChanges.unit_moves(2))
    for action, dr, dc in transitions:
        omega.record(action, np.array([dr, dc], dtype=float))
    assert int(omega.transitions.sum()) == len(transitions)
    # Single-label Sigma: every transition is counted once or is unclassified.
    assert int(omega.counts.sum()) + omega.unclassified == len(transitions)
    probs = omega.probabilities()
    assert np.all((probs >= 0) & (probs <= 1))
    assert np.all(probs.sum(axis=1) <= 1 + 1e-12)


def test_wilson_lower_bound():
    assert wilson_lower_bound(0, 0) == 0.0
    assert wilson_lower_bound(10, 10) < 1.0
    assert wilson_lower_bound(1000, 1000) > wilson_lower_bound(10, 10)
