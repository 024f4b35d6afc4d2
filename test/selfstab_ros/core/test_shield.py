"""The shield on a linear toy lander: the nominal kept where nothing is known, a broken action
never played, a backup predicted to recover chosen, and the toy flown back into Z."""
import numpy as np
import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.strategies.shield import ShieldConfig, ShieldStrategy

NOOP, LEFT, MAIN, RIGHT = range(4)


def config(**changes):
    """The toy's shield: its feature space, legs down unserved, the ground at y = 0."""
    settings = {'depends_on': ('vx', 'vy', 'angle', 'angular_velocity'),
                'angles': ('angle',), 'serves': ('leg1:-inf:0.5', 'leg2:-inf:0.5'),
                'ground': False, **changes}
    return ShieldConfig(**settings)


@pytest.fixture(scope='module')
def toy_model(toy_lander):
    return toy_lander.model()


@pytest.fixture
def shield(toy_model):
    return ShieldStrategy(toy_model, config())


def state(x, y=0.8, vx=0.0, vy=0.0, angle=0.0, spin=0.0, legs=0.0):
    return np.array([x, y, vx, vy, angle, spin, legs, legs])


def flight(toy, shield, start, nominal, steps, dead=()):
    """Fly the toy under the shield's choices; return the states and the played actions."""
    rng = np.random.default_rng(0)
    shield.reset()
    shield.begin(start, start)
    states, actions = [start], []
    for _ in range(steps):
        s = states[-1]
        action = shield.choose_with_nominal(s, s, nominal).action
        nxt = toy.step(s, action, dead, rng)
        shield.witness(s, action, nxt)
        states.append(nxt)
        actions.append(action)
        if nxt[1] <= 0.0:
            break
    return np.asarray(states), actions


def test_where_the_model_knows_nothing_the_nominal_is_kept(shield):
    for s in (state(0.5, y=0.0, legs=1.0),  # on its legs: the model does not serve contact
              state(0.5, vx=4.0)):  # far beyond any recorded velocity
        nudge = shield.choose_with_nominal(s, s, MAIN)
        assert nudge.action == MAIN and nudge.keeps_nominal
    assert shield.stats.kept == 2 and shield.stats.overrides == 0


def test_a_backup_predicted_to_recover_is_chosen(shield):
    s = state(0.3)
    nudge = shield.choose_with_nominal(s, s, NOOP)
    assert not nudge.keeps_nominal and shield.incumbent is not None
    shield.rollouts(s, [shield.incumbent])
    assert shield.cost.ok[0] and not shield.cost.failed[0]


def test_the_toy_is_flown_back_into_z_without_touching_down_outside(toy_lander, shield):
    states, actions = flight(toy_lander, shield, state(0.5), NOOP, 300)
    inside = np.flatnonzero(np.abs(states[:, 0]) <= toy_lander.LAMBDA)
    assert len(inside) and inside[0] <= 200
    assert (states[:inside[0], 1] > 0.05).all()  # airborne until back inside
    assert set(actions) - {NOOP}  # it overrode the nominal


@pytest.mark.parametrize('dead', [LEFT, RIGHT])
def test_a_dead_engine_is_found_and_never_played_again(toy_lander, shield, dead):
    states, actions = flight(toy_lander, shield, state(0.5), dead, 300, dead=(dead,))
    assert shield.broken == {dead}
    uses = shield.detector.config.min_uses
    found = next(i for i in range(len(actions)) if actions[:i + 1].count(dead) >= uses)
    assert dead not in actions[found + 10:]  # within the detector's window of uses
    rng = np.random.default_rng(3)
    for s in toy_lander.random_states(rng, 30):  # outside Z, the broken one as the nominal
        s[0] = 0.3 + 0.6 * rng.random()
        shield.begin(s, s)
        assert shield.choose_with_nominal(s, s, dead).action != dead


def test_hands_off_keeps_the_nominal_while_an_action_is_broken(toy_lander, toy_model):
    shield = ShieldStrategy(toy_model, config(fault_response='hands_off'))
    flight(toy_lander, shield, state(0.5), LEFT, 120, dead=(LEFT,))
    assert shield.broken == {LEFT}
    s = state(0.6)
    nudge = shield.choose_with_nominal(s, s, LEFT)
    assert nudge.action == LEFT and nudge.keeps_nominal


@pytest.mark.parametrize('changes, word', [({'fault_response': 'panic'}, 'fault_response'),
                                           ({'samples': -1}, 'samples'),
                                           ({'horizon': 2}, 'horizon'),
                                           ({'serves': ('leg1:1',)}, 'bound')])
def test_bad_settings_are_config_errors_naming_them(toy_model, changes, word):
    with pytest.raises(ConfigError, match=word):
        ShieldStrategy(toy_model, config(**changes))


def test_a_model_without_the_roles_or_transitions_is_refused(toy_lander, toy_model):
    with pytest.raises(ConfigError, match='attributes'):
        ShieldStrategy(toy_model, config(tilt='pitch'))
    with pytest.raises(ConfigError, match='actions'):
        ShieldStrategy(toy_model, config(thrust='boost'))
    empty = toy_lander.model(toy_lander.record(n=0))
    with pytest.raises(ConfigError, match='transitions'):
        ShieldStrategy(empty, config())


def test_keep_nominal_leaves_a_nominal_predicted_to_come_back_and_overrides_one_that_falls(
        toy_lander, toy_model, shield):
    # a nominal that flies the toy back: the shield's own flights from a few starts
    pairs = []
    for x in (0.4, 0.5, 0.6, -0.5):
        states, actions = flight(toy_lander, shield, state(x), NOOP, 300)
        pairs += list(zip(states[:-1], actions))
    keeper = ShieldStrategy(toy_model, config(keep_nominal=True))
    assert keeper.records_nominal
    s, first = pairs[0]
    assert not keeper.choose_with_nominal(s, s, first).keeps_nominal  # nothing recorded yet
    for r, a in pairs:
        keeper.record_nominal(r, a)
    assert keeper.nominal_rollout(s, first)
    nudge = keeper.choose_with_nominal(s, s, first)
    assert nudge.keeps_nominal and nudge.action == first and keeper.stats.kept == 1
    # a nominal that only ever idles falls to the ground outside Z: overridden
    idle = ShieldStrategy(toy_model, config(keep_nominal=True))
    for r, _ in pairs:
        idle.record_nominal(r, NOOP)
    assert not idle.nominal_rollout(s, NOOP)
    assert not idle.choose_with_nominal(s, s, NOOP).keeps_nominal


def test_without_keep_nominal_the_shield_records_nothing(shield):
    assert not shield.records_nominal and shield.nominal_model is None


def test_the_nominal_models_lookup_is_its_prediction():
    from selfstab_ros.core.strategies.nominal_model import NominalModel
    rng = np.random.default_rng(6)
    m = NominalModel(3, 4, k=5)
    for s in rng.normal(size=(500, 3)):
        m.record(s, int(rng.integers(4)))
    queries = rng.normal(size=(200, 3))
    predicted = m.predict(queries)
    assert [m.lookup(q) for q in queries] == predicted.tolist()
