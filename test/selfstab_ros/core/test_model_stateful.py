"""A stateful Hypothesis test of a model that learns online, is saved and loaded and merged."""
import shutil
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from selfstab_ros.core import (
    Box,
    Metric,
    Mode,
    SafetyModel,
    SignStateChanges,
    Stabilizer,
    StabilizerConfig,
)

CELL, PSI_CAP, STORE_CAP = 0.25, 30, 40
coordinate = st.floats(-2.5, 2.5, allow_nan=False)
states = st.tuples(coordinate, coordinate).map(np.array)
deltas = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)).map(np.array)


def empty_model(seed=0):
    return SafetyModel.empty(['push', 'pull'], Box.from_bounds((-3, -3), (3, 3)),
                             Box.from_bounds((-1, -1), (1, 1)), Metric.named('euclidean'),
                             SignStateChanges.for_attributes(('x', 'v'), 0.01),
                             visited_cell_size=CELL, visited_capacity=PSI_CAP, visited_seed=seed,
                             transition_capacity=STORE_CAP, transition_seed=seed)


class LearningModel(RuleBasedStateMachine):
    """Learn, decide, save/load and merge in any order; the model's invariants always hold."""

    def __init__(self):
        super().__init__()
        self.dir = Path(tempfile.mkdtemp(prefix='selfstab-stateful-'))
        self.model = empty_model()
        self.stabilizer = Stabilizer(self.model, StabilizerConfig(strategy='lookahead'))
        self.learned = 0

    def teardown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    @rule(s=states, a=st.integers(0, 1), d=deltas)
    def learn(self, s, a, d):
        self.stabilizer.learn(s, a, np.clip(s + d, -3, 3))
        self.learned += 1

    @rule(s=states)
    def decide(self, s):
        decision = self.stabilizer.step(s)
        if decision.safe:
            assert decision.mode is Mode.SAFE and decision.action is None
        if decision.mode is Mode.NUDGE:
            assert 0 <= decision.action < 2

    @rule()
    def save_and_load(self):
        loaded = SafetyModel.load(self.model.save(self.dir / 'm.npz'))
        assert loaded.header() == self.model.header()
        assert loaded.omega == self.model.omega
        np.testing.assert_array_equal(loaded.visited.states, self.model.visited.states)
        np.testing.assert_array_equal(loaded.transitions.next_states,
                                      self.model.transitions.next_states)

    @precondition(lambda self: not self.stabilizer.recovering)
    @rule(seed=st.integers(0, 2**16), n=st.integers(0, 30))
    def merge_a_part(self, seed, n):
        rng = np.random.default_rng(seed)
        part = empty_model(seed + 1)
        for _ in range(n):
            s = rng.uniform(-2.5, 2.5, 2)
            part.observe(s, int(rng.integers(2)), np.clip(s + rng.normal(0, 0.1, 2), -3, 3))
        self.model.merge(part)
        self.learned += n
        self.stabilizer.refresh_targets()

    @invariant()
    def bounded_and_consistent(self):
        model = self.model
        assert int(model.omega.transitions.sum()) == self.learned
        assert model.transitions.seen == self.learned
        assert len(model.transitions) == min(self.learned, STORE_CAP)
        assert len(model.visited) <= PSI_CAP
        psi = model.visited.states
        assert np.all(model.safe.contains_many(psi)) if len(psi) else True
        assert len(np.unique(np.floor(psi / CELL), axis=0)) == len(psi)
        assert self.stabilizer.target_count <= PSI_CAP


TestLearningModel = LearningModel.TestCase
TestLearningModel.settings = settings(max_examples=25, stateful_step_count=30, deadline=None)
