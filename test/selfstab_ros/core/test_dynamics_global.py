"""The global learned dynamics: a linear system recovered, unknown outside support and bounds."""
import numpy as np
import pytest

from selfstab_ros.core.dynamics_global import Bound, GlobalDynamics, parse_bound
from selfstab_ros.core.dynamics_spec import DynamicsSpec
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.transitions import TransitionStore

NAMES = ('p', 'q', 'v')


def linear_system(seed=0, actions=3):
    """Per action a random W: s' = s + [1, s] @ W[a]."""
    rng = np.random.default_rng(seed)
    return rng.normal(scale=0.2, size=(actions, 1 + len(NAMES), len(NAMES)))


def next_of(weights, states, actions):
    phi = np.hstack([np.ones((len(states), 1)), states])
    return states + np.einsum('nf,nfd->nd', phi, weights[actions])


def store_of(weights, n=600, seed=1, low=-1.0, high=1.0):
    rng = np.random.default_rng(seed)
    states = rng.uniform(low, high, size=(n, len(NAMES)))
    actions = rng.integers(0, len(weights), n)
    store = TransitionStore(len(NAMES), len(weights), capacity=n)
    for s, a, s2 in zip(states, actions, next_of(weights, states, actions)):
        store.add(s, int(a), s2)
    return store


def test_a_linear_system_is_recovered_and_predicted_where_it_was_recorded():
    weights = linear_system()
    dyn = GlobalDynamics(store_of(weights), DynamicsSpec.everything(NAMES))
    assert dyn.samples.min() > 0 and dyn.feature_dim == 1 + len(NAMES)
    rng = np.random.default_rng(2)
    states = rng.uniform(-0.9, 0.9, size=(50, len(NAMES)))
    actions = rng.integers(0, len(weights), 50)
    np.testing.assert_allclose(dyn.predict(states, actions), next_of(weights, states, actions),
                               atol=1e-4)
    assert dyn.known(states, actions).all()
    assert dyn.residual_scale.max() < 1e-4  # the fit explains the record


def test_outside_the_recorded_support_nothing_is_known():
    weights = linear_system()
    dyn = GlobalDynamics(store_of(weights), DynamicsSpec.everything(NAMES), margin=0.1)
    inside = np.array([[0.5, -0.5, 0.0]])
    far = np.array([[0.0, 0.0, 1.5]])  # v beyond the record's [-1, 1] widened by 10% of 2
    for a in range(len(weights)):
        assert dyn.known(inside, [a])[0] and not dyn.known(far, [a])[0]
    assert dyn.support(far, [0])[0] == 0 and dyn.support(inside, [0])[0] == dyn.samples[0]


def test_an_attribute_the_dynamics_do_not_depend_on_is_no_support_limit():
    weights = linear_system()
    weights[:, 1, :] = 0.0  # the change does not depend on p
    spec = DynamicsSpec(NAMES, ('q', 'v'))
    dyn = GlobalDynamics(store_of(weights), spec)
    far_p = np.array([[25.0, 0.2, -0.3]])
    assert dyn.known(far_p, [1])[0]
    np.testing.assert_allclose(dyn.predict(far_p, [1]), next_of(weights, far_p, np.array([1])),
                               atol=1e-4)


def test_outside_the_served_bounds_nothing_is_known_and_nothing_is_fitted():
    weights = linear_system()
    store = store_of(weights)
    served = GlobalDynamics(store, DynamicsSpec.everything(NAMES),
                            serves=[Bound('q', -0.5, 0.5)])
    everything = GlobalDynamics(store, DynamicsSpec.everything(NAMES))
    assert (served.samples < everything.samples).all()
    state = np.array([[0.0, 0.8, 0.0]])  # recorded, but outside the served q range
    assert everything.known(state, [0])[0] and not served.known(state, [0])[0]
    assert served.known(np.array([[0.0, 0.3, 0.0]]), [0])[0]


def test_an_action_with_too_few_transitions_is_unknown_everywhere():
    weights = linear_system()
    store = store_of(weights, n=600)
    few = TransitionStore(len(NAMES), 4, capacity=700)
    for s, a, s2 in zip(store.states, store.actions, store.next_states):
        few.add(s, int(a), s2)
    few.add(np.zeros(3), 3, np.ones(3))  # one transition of action 3
    dyn = GlobalDynamics(few, DynamicsSpec.everything(NAMES))
    assert dyn.samples[3] == 0 and not dyn.known(np.zeros((1, 3)), [3])[0]


@pytest.mark.parametrize('text', ['q', 'q:1', 'q:a:1', ':0:1', 'q:1:0', 3])
def test_a_bad_bound_is_a_config_error_naming_it(text):
    with pytest.raises(ConfigError, match='bound'):
        parse_bound(text)


def test_a_bound_of_no_attribute_and_a_negative_ridge_are_config_errors():
    store = store_of(linear_system())
    with pytest.raises(ConfigError, match="'w'"):
        GlobalDynamics(store, DynamicsSpec.everything(NAMES), serves=[Bound('w', 0, 1)])
    with pytest.raises(ConfigError, match='ridge'):
        GlobalDynamics(store, DynamicsSpec.everything(NAMES), ridge=-1.0)
    assert parse_bound('q:-inf:0.5') == ('q', -np.inf, 0.5)


def test_an_unknown_step_says_which_attribute_is_off_the_record_or_out_of_service():
    weights = linear_system()
    dyn = GlobalDynamics(store_of(weights), DynamicsSpec.everything(NAMES),
                         serves=[Bound('q', -0.9, 0.9)])
    region, why = dyn.missing(np.array([0.0, 0.0, 1.5]), 1, ('a', 'b', 'c'))
    assert region == 'v above the recorded range'
    assert why.startswith("v=+1.50 is above the range 'b' was recorded in")
    region, why = dyn.missing(np.array([0.0, 0.95, 0.0]), 1)
    assert region == 'q outside where the model applies' and '-0.9..0.9' in why


def test_the_checks_global_predictor_knows_what_the_fit_knows_at_both_ends():
    from selfstab_ros.core.recoverability_continuous import GlobalPredictor

    weights = linear_system()
    dyn = GlobalDynamics(store_of(weights), DynamicsSpec.everything(NAMES),
                         serves=[Bound('q', -0.9, 0.9)])
    pred = GlobalPredictor(dyn, ('a', 'b', 'c'))
    states = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, 1.5], [0.0, 0.0, 0.0]])
    actions = np.array([0, 0, 3])  # 3: the recorded behaviour, which this model has not
    nxt, known = pred.query(states, actions)
    np.testing.assert_allclose(nxt[0], next_of(weights, states[:1], actions[:1])[0], atol=1e-4)
    assert known.tolist() == [True, False, False]
    assert pred.describe(states[1], 0)[0] == 'v above the recorded range'
    assert pred.describe(states[2], 3)[0] == 'nominal outside Z'
    # a step that ends outside the served bounds is unknown, and says so
    pushes = np.zeros_like(weights)
    pushes[:, 0, 1] = 0.3  # every action moves q up by 0.3
    dyn = GlobalDynamics(store_of(pushes, low=-0.6, high=0.6), DynamicsSpec.everything(NAMES),
                         serves=[Bound('q', -0.9, 0.9)])
    edge = np.array([[0.0, 0.65, 0.0]])  # recorded, but its step ends at q = 0.95
    _, known = GlobalPredictor(dyn).query(edge, np.array([0]))
    assert not known[0]
    assert GlobalPredictor(dyn).describe(edge[0], 0)[0] == 'q outside where the model applies'
