"""The learned dynamics: declared invariances, angles, the body frame, unknown where no data."""
import math

import numpy as np
import pytest

from selfstab_ros.core.dynamics import DynamicsSpec, LearnedDynamics, wrap
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.transitions import TransitionStore
from selfstab_ros.worlds.diffdrive import DiffDriveWorld, WaypointPolicy

NAMES = ('x', 'y', 'yaw', 'v', 'w')
BASE = {'depends_on': ['v', 'w'], 'angles': ['yaw'],
        'body_frame': {'position': ['x', 'y'], 'heading': 'yaw'},
        'scale': {'v': 0.1, 'w': 0.3}, 'neighbors': 16, 'radius': 1.0, 'min_support': 4}


def drive_store(steps=3000, seed=1):
    """A drive of the waypoint policy inside Z (|x|, |y| <= 1 all along)."""
    world = DiffDriveWorld()
    s = world.reset(seed=seed)
    policy = WaypointPolicy(seed)
    store = TransitionStore(5, 5, capacity=steps)
    for _ in range(steps):
        a = policy.choose(s)
        s2 = world.step_action(a)
        store.add(s, a, s2)
        s = s2
    assert np.abs(store.states[:, :2]).max() <= 1.0
    return store


def true_next(state, action, steps=1):
    world = DiffDriveWorld()
    world.reset(state=np.asarray(state, dtype=np.float64))
    for _ in range(steps):
        out = world.step_action(action)
    return out


def test_a_drive_inside_z_predicts_outside_it_when_position_is_declared_irrelevant():
    store = drive_store()
    spec = DynamicsSpec.from_mapping(BASE, NAMES)
    dyn = LearnedDynamics.for_model(type('M', (), {'spec': {'dynamics': BASE},
                                                   'state_names': NAMES,
                                                   'transitions': store})(), store)
    assert (dyn.k, dyn.radius, dyn.min_support) == (16, 1.0, 4)
    # far outside the recorded positions, facing north, cruising: forward goes north
    state = np.array([2.5, -2.2, math.pi / 2, 0.3, 0.0])
    q = dyn.query(state[None, :], [0])
    assert q.known[0]
    np.testing.assert_allclose(q.next_states[0], true_next(state, 0), atol=2e-3)
    # the same without the declaration: every attribute counts, nothing known out there
    everything = LearnedDynamics(store, DynamicsSpec.everything(NAMES), k=16, radius=1.0,
                                 min_support=4)
    assert not everything.known(state[None, :], [0])[0]
    assert spec.state_dependent and not DynamicsSpec.everything(NAMES).state_dependent


def test_turns_across_pi_are_small_turns_and_predicted_angles_wrap():
    store = TransitionStore(5, 5, capacity=400)
    rng = np.random.default_rng(3)
    for _ in range(400):  # turning left at 1 rad/s around the +-pi seam
        s = np.array([0.0, 0.0, math.pi - rng.uniform(0, 0.1), 0.0, 1.0])
        s2 = s.copy()
        s2[2] = wrap(s[2] + 0.1)
        store.add(s, 2, s2)
    assert (store.next_states[:, 2] < 0).mean() > 0.9  # most crossed the seam
    dyn = LearnedDynamics(store, DynamicsSpec.from_mapping(BASE, NAMES), k=16, radius=1.0,
                          min_support=4)
    np.testing.assert_allclose(dyn.mean_delta[2][2], 0.1, atol=1e-9)
    nxt = dyn.predict([[0.0, 0.0, 3.1, 0.0, 1.0]], [2])[0]
    assert nxt[2] == pytest.approx(wrap(3.2), abs=1e-6) and -math.pi <= nxt[2] < math.pi


def test_where_no_transition_is_near_the_query_is_unknown_and_the_report_says_where():
    store = drive_store(2000)
    dyn = LearnedDynamics(store, DynamicsSpec.from_mapping(BASE, NAMES), k=16, radius=1.0,
                          min_support=4)
    kicked = np.array([[1.5, 0.0, 0.0, 0.0, 2.4]])  # a turn rate no drive reaches
    q = dyn.query(kicked, [4])
    assert not q.known[0] and q.support[0] < 4
    assert dyn.missing_region(kicked[0], 4) == 'w above the recorded range'
    text = dyn.describe_missing(kicked[0], 4, ('forward', 'back', 'left', 'right', 'brake'))
    assert "'brake' within 1 of v=+0.00, w=+2.40 (recorded" in text


def test_the_linearisation_is_the_first_order_expansion_of_the_prediction():
    store = drive_store(2000)
    dyn = LearnedDynamics(store, DynamicsSpec.from_mapping(BASE, NAMES), k=16, radius=1.0,
                          min_support=4)
    center = np.array([0.3, -0.2, 0.7, 0.3, 0.0])
    fit = dyn.around(center)
    assert fit.local[0] and fit.local[2]  # forward and left are recorded there
    for eps in (1e-4, -1e-4):  # a small heading change: the rotation's derivative is in it
        probe = center + np.array([0.0, 0.0, eps, 0.0, 0.0])
        np.testing.assert_allclose(fit.predict(probe[None, :], np.array([0]))[0],
                                   dyn.predict(probe[None, :], [0])[0], atol=1e-7)


def test_a_bad_dynamics_mapping_is_a_config_error():
    for body, says in (({'depends_on': ['z']}, "'z' is not a state attribute"),
                       ({'body_frame': {'position': ['x', 'y'], 'heading': 'yaw'}},
                        'must be one of dynamics.angles'),
                       ({'radius': 0}, 'radius must be > 0'),
                       ({'bogus': 1}, 'unknown keys')):
        with pytest.raises(ConfigError, match=says):
            DynamicsSpec.from_mapping(body, NAMES)
