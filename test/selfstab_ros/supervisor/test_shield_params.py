"""The shield's parameters (``shield.*``) from a params file, and its fault verdicts as the
arbiter's events: pure (no ROS), on the linear toy lander."""
from __future__ import annotations

import numpy as np
import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.strategies.shield import ShieldStrategy
from selfstab_ros.supervisor import prepare

SHIELD = """/**:
  ros__parameters:
    strategy: shield
    nudge_period: 1
    exit_hysteresis: 1
    trigger: paired
    between_nudges: nominal
    actions: [noop, left, main, right]
    shield:
      horizon: 120
      samples: 8
      depends_on: [vx, vy, angle, angular_velocity]
      angles: [angle]
      serves: ['leg1:-inf:0.5', 'leg2:-inf:0.5']
      faults: true
      fault_response: replan
"""


@pytest.fixture(scope='module')
def toy_model(toy_lander):
    return toy_lander.model()


def supervision(tmp_path, toy_model, old='', new=''):
    path = tmp_path / 'shield.yaml'
    text = SHIELD.replace(old, new) if old else SHIELD
    assert text != SHIELD or not old
    path.write_text(text)
    return prepare.from_params_file(path, toy_model)


def test_the_shield_block_reaches_the_strategy(tmp_path, toy_model):
    strategy = supervision(tmp_path, toy_model).new_stabilizer().strategy
    assert isinstance(strategy, ShieldStrategy)
    c = strategy.config
    assert (c.horizon, c.samples, c.faults, c.fault_response) == (120, 8, True, 'replan')
    assert c.depends_on == ('vx', 'vy', 'angle', 'angular_velocity') and c.angles == ('angle',)
    assert c.serves == ('leg1:-inf:0.5', 'leg2:-inf:0.5')
    assert strategy.dynamics.spec.angles == ('angle',)


@pytest.mark.parametrize('old, new, key', [
    ('horizon: 120', 'horizon: 5', 'shield.horizon'),
    ('samples: 8', 'samples: -1', 'shield.samples'),
    ('fault_response: replan', 'fault_response: panic', 'shield.fault_response'),
    ("serves: ['leg1:-inf:0.5', 'leg2:-inf:0.5']", "serves: ['leg1:1']", 'shield.serves'),
    ("serves: ['leg1:-inf:0.5', 'leg2:-inf:0.5']", "serves: ['knee:0:1']", 'shield.serves'),
    ('depends_on: [vx,', 'depends_on: [speed,', 'shield.depends_on'),
    ('angles: [angle]', 'angles: [x]', 'shield.angles'),
    ('faults: true', 'faults: 3', 'shield.faults'),
])
def test_a_bad_shield_value_is_a_one_line_config_error_naming_its_key(tmp_path, toy_model,
                                                                      old, new, key):
    with pytest.raises(ConfigError) as info:
        supervision(tmp_path, toy_model, old, new).new_stabilizer()
    assert key in str(info.value) and '\n' not in str(info.value)


def test_the_arbiter_says_action_broken_when_an_engine_stops_working(tmp_path, toy_lander,
                                                                     toy_model):
    arbiter = supervision(tmp_path, toy_model).new_arbiter()
    arbiter.reset()
    rng = np.random.default_rng(4)
    left = toy_lander.ACTIONS.index('left')
    s = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # inside Z: the nominal plays
    events = []
    for t in range(120):
        # a nominal that hovers (main when falling) and fires every engine now and then
        nominal = 2 if s[3] < -0.05 else int(rng.integers(0, 4))
        command = arbiter.step(s, nominal)
        events += [(t, e.kind, e.reason) for e in command.events
                   if e.kind.startswith('action_')]
        played = nominal if command.action is None else command.action
        s = toy_lander.step(s, played, dead=(left,) if t >= 40 else (), rng=rng)
    assert abs(s[0]) < toy_lander.LAMBDA and s[1] > 0.5  # it stayed inside Z, in the air
    assert [k for _, k, _ in events] == ['action_broken']
    t, _, reason = events[0]
    assert 40 < t <= 40 + 60 and "'left'" in reason
    assert arbiter.stabilizer.broken_actions == (left,)
