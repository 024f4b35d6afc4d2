import numpy as np
import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import EUCLIDEAN
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.recoverability_continuous import (
    NearestTransitionPredictor,
    OmegaMeanPredictor,
    check_continuous,
    simulate_recovery,
)
from selfstab_ros.core.regions import Box
from selfstab_ros.core.stabilizer import Stabilizer, StabilizerConfig
from selfstab_ros.core.state_changes import SignStateChanges

STEPS = np.array([(0.05, 0.0), (-0.05, 0.0), (0.0, 0.05), (0.0, -0.05)])  # E W N S


def trained(actions_seen=(0, 1, 2, 3), n=3000, seed=1, transition_capacity=100_000):
    model = SafetyModel.empty(('E', 'W', 'N', 'S'), Box((-3.0, -3.0), (3.0, 3.0)),
                              Box((-1.0, -1.0), (1.0, 1.0)), EUCLIDEAN,
                              SignStateChanges.for_attributes(('x', 'y'), 0.01, 0.05),
                              state_names=('x', 'y'), transition_capacity=transition_capacity)
    rng = np.random.default_rng(seed)
    s = np.zeros(2)
    for _ in range(n):
        a = int(rng.choice(actions_seen))
        s2 = s + STEPS[a]
        if np.any(np.abs(s2) > 0.9):  # the policy keeps well inside Z: no move out
            continue
        model.observe(s, a, s2)
        s = s2
    return model


def test_a_model_that_saw_every_move_recovers_every_sample():
    model = trained()
    report = check_continuous(model, OmegaMeanPredictor(model), StabilizerConfig('greedy'),
                              samples=80, max_steps=200, seed=4)
    assert report.samples == 80 and report.holds and report.share == 1.0
    assert 0 < report.mean_steps <= report.max_steps <= 200
    assert 'HOLDS' in report.to_text()


def test_greedy_stalls_when_eta_lies_on_the_edge_of_z():
    # A visited state on Z's corner as eta: just outside Z in y, greedy keeps nudging x back
    # and forth across eta's x (the x error outweighs the y error). The check finds it.
    model = trained()
    model.observe((-0.95, -0.95), 1, (-1.0, -1.0))
    stabilizer = Stabilizer(model, StabilizerConfig('greedy'))
    out = simulate_recovery(stabilizer, OmegaMeanPredictor(model), np.array([-1.726, -2.46]))
    assert not out.recovered and out.reason == 'no Z within 200 steps'
    assert simulate_recovery(stabilizer, OmegaMeanPredictor(model),
                             np.array([1.5, 0.0])).recovered  # elsewhere it recovers


def test_a_never_seen_direction_fails_where_it_is_needed():
    model = trained(actions_seen=(0, 2, 3))  # never drove W: -x unknown
    report = check_continuous(model, OmegaMeanPredictor(model), StabilizerConfig('greedy'),
                              samples=100, max_steps=200, seed=4)
    assert not report.holds and 0 < report.share < 1
    worst_label, n, ok = report.regions[0]
    assert 'x above Z' in worst_label and ok == 0
    # every sample west of Z (x below) recovers: E is known
    below = [(n, ok) for label, n, ok in report.regions if 'x below Z' in label]
    assert below and all(ok == n > 0 for n, ok in below)
    text = report.to_text()
    assert 'FAILS' in text and 'worst regions' in text


def test_nearest_transition_predictor_follows_state_dependent_effects():
    states = np.array([[0.0, 0.0], [2.0, 0.0]])
    next_states = np.array([[0.1, 0.0], [2.0, 0.3]])  # E moves +x near 0, +y near 2
    pred = NearestTransitionPredictor(states, np.array([0, 0]), next_states, EUCLIDEAN, 2)
    out = pred.predict(np.array([[0.2, 0.0], [1.9, 0.0], [5.0, 5.0]]), np.array([0, 0, 1]))
    assert np.allclose(out, [[0.3, 0.0], [1.9, 0.3], [5.0, 5.0]])  # action 1 never seen


def test_empty_psi_and_bad_arguments_are_config_errors():
    model = trained(n=0)
    with pytest.raises(ConfigError, match='no safe visited state'):
        check_continuous(model, OmegaMeanPredictor(model), StabilizerConfig())
    with pytest.raises(ConfigError, match='samples and max_steps'):
        check_continuous(trained(n=10), OmegaMeanPredictor(model), StabilizerConfig(),
                         samples=0)
