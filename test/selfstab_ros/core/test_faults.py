"""The fault detector: a dead action flagged within its first uses, no alarm on clean flight."""
import numpy as np
import pytest

from selfstab_ros.core.dynamics_global import GlobalDynamics
from selfstab_ros.core.dynamics_spec import DynamicsSpec
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.faults import FaultConfig, FaultDetector

DEPENDS = ('vx', 'vy', 'angle', 'angular_velocity')


@pytest.fixture
def detector(toy_lander):
    spec = DynamicsSpec(toy_lander.NAMES, DEPENDS, ('angle',))
    dynamics = GlobalDynamics(toy_lander.record(), spec)
    return FaultDetector(dynamics, idle=toy_lander.ACTIONS.index('noop'))


def fly(toy_lander, detector, steps, seed, dead=()):
    """Random actions from random flight states; return (action, observation, event) of each
    verdict change and the uses of each action before it."""
    rng = np.random.default_rng(seed)
    states = toy_lander.random_states(rng, steps)
    uses = np.zeros(len(toy_lander.ACTIONS), dtype=int)
    events = []
    for s, a in zip(states, rng.integers(0, len(toy_lander.ACTIONS), steps)):
        uses[a] += 1
        event = detector.observe(s, int(a), toy_lander.step(s, int(a), dead, rng))
        if event is not None:
            events.append((event, uses.copy()))
    return events


@pytest.mark.parametrize('dead', [1, 2, 3])
def test_a_dead_action_is_broken_within_its_first_window_of_uses_and_no_other(toy_lander,
                                                                              detector, dead):
    events = fly(toy_lander, detector, 400, seed=5, dead=(dead,))
    assert [(e.action, e.broken) for e, _ in events] == [(dead, True)]
    event, uses = events[0]
    assert uses[dead] <= detector.config.window  # three of the last four uses
    assert event.mean_z < detector.config.broken_below
    assert detector.broken == {dead}


def test_clean_flight_raises_no_alarm(toy_lander, detector):
    assert fly(toy_lander, detector, 2000, seed=6) == []
    assert detector.broken == set() and detector.observed == 2000


def test_a_repaired_action_works_again_and_reset_forgets(toy_lander, detector):
    fly(toy_lander, detector, 200, seed=7, dead=(1,))
    assert detector.broken == {1}
    events = fly(toy_lander, detector, 400, seed=8)
    assert [(e.action, e.broken) for e, _ in events] == [(1, False)]
    fly(toy_lander, detector, 200, seed=9, dead=(3,))
    detector.reset()
    assert detector.broken == set()


def test_a_push_and_the_idle_action_say_nothing(toy_lander, detector):
    s = np.array([0.0, 0.8, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    pushed = toy_lander.step(s, 1)
    pushed[2] += 0.5  # a shove on top of the left engine's push: no action explains it
    assert detector.share(s, 1, pushed) is None
    assert detector.share(s, 0, toy_lander.step(s, 0)) is None
    assert detector.share(s, 1, toy_lander.step(s, 1)) == pytest.approx(1.0, abs=0.05)
    assert detector.share(s, 1, toy_lander.step(s, 0)) == pytest.approx(0.0, abs=0.05)


@pytest.mark.parametrize('changes, word', [({'min_uses': 0}, 'min_uses'),
                                           ({'min_uses': 11}, 'min_uses'),
                                           ({'broken_below': 0.8}, 'broken_below'),
                                           ({'gate': 0.0}, 'gate')])
def test_bad_thresholds_are_config_errors_naming_them(changes, word):
    with pytest.raises(ConfigError, match=word):
        FaultConfig(**changes)


def test_a_dead_engine_is_judged_where_only_the_engines_were_recorded(toy_lander):
    # the idle action recorded at small spin only (a policy fires its engines while spinning):
    # uses at a fast spin are judged against the idle fit all the same
    from selfstab_ros.core.transitions import TransitionStore

    full = toy_lander.record()
    calm = (full.actions != 0) | (np.abs(full.states[:, 5]) < 0.3)
    store = TransitionStore(len(toy_lander.NAMES), len(toy_lander.ACTIONS),
                            capacity=int(calm.sum()), seed=0)
    for s, a, s2 in zip(full.states[calm], full.actions[calm], full.next_states[calm]):
        store.add(s, int(a), s2)
    spec = DynamicsSpec(toy_lander.NAMES, DEPENDS, ('angle',))
    detector = FaultDetector(GlobalDynamics(store, spec), idle=0)
    spinning = np.array([0.0, 0.8, 0.1, 0.0, 0.1, 0.9, 0.0, 0.0])
    assert not detector.dynamics.known(spinning[None], [0])[0]
    assert detector.share(spinning, 1, toy_lander.step(spinning, 1, dead=(1,))) == \
        pytest.approx(0.0, abs=0.1)
    for _ in range(3):
        event = detector.observe(spinning, 1, toy_lander.step(spinning, 1, dead=(1,)))
    assert event is not None and event.broken and event.action == 1
