"""The value strategy on the diff-drive base, and which strategies serve which robot."""
import math

import numpy as np
import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.spec import load_spec, spec_from_dict
from selfstab_ros.core.stabilizer import Mode, Stabilizer, StabilizerConfig
from selfstab_ros.core.strategies import (
    GridAxis,
    ValueConfig,
    make_strategy,
    strategies_for,
    strategy_problem,
)
from selfstab_ros.worlds.diffdrive import (
    ACTIONS,
    BACK,
    BRAKE,
    FORWARD,
    LEFT,
    RIGHT,
    DiffDriveWorld,
    WaypointPolicy,
)

SPEC = 'config/diffdrive_spec.yaml'
COARSE = ValueConfig(grid=('x:13', 'y:13', 'yaw:16', 'v:-0.3:0.3:3', 'w:-1.0:1.0:3'), hold=5)


@pytest.fixture(scope='module')
def model():
    m = load_spec(SPEC).build_model()
    world = DiffDriveWorld()
    s = world.reset(seed=1)
    policy = WaypointPolicy(1)
    for _ in range(3000):
        a = policy.choose(s)
        s2 = world.step_action(a)
        m.learn_step(s, a, s2)
        s = s2
    return m


def test_facing_across_the_way_to_z_it_turns_first_then_drives_in(model):
    stabilizer = Stabilizer(model, StabilizerConfig(), strategy=make_strategy(
        'value', model, config=COARSE))
    world = DiffDriveWorld()
    s = world.reset(state=np.array([2.0, 0.2, math.pi / 2, 0.0, 0.0]))  # east of Z, facing N
    actions = []
    for _ in range(200):
        d = stabilizer.step(s)
        if d.mode is Mode.SAFE:
            break
        a = int(d.action) if d.mode is Mode.NUDGE else BRAKE
        actions.append(a)
        s = world.step_action(a)
    assert max(abs(s[0]), abs(s[1])) <= 1.0, 'back inside Z'
    first_drive = min(actions.index(a) for a in (FORWARD, BACK) if a in actions)
    turns = [a for a in actions[:first_drive] if a in (LEFT, RIGHT)]
    assert len(turns) >= 10  # about pi/2 at 1 rad/s before driving: "turn, then drive"
    assert actions.count(FORWARD) + actions.count(BACK) > 20


def test_greedy_and_lookahead_refuse_a_base_whose_moves_depend_on_its_heading(model):
    assert strategies_for(model) == ('plan', 'value')
    reason = strategy_problem('greedy', model)
    assert reason and 'one mean change per action' in reason and 'v, w' in reason
    with pytest.raises(ConfigError, match='use plan or value'):
        make_strategy('lookahead', model)
    with pytest.raises(ConfigError, match='use plan or value'):
        Stabilizer(model, StabilizerConfig('greedy'))
    data = dict(load_spec(SPEC).data)
    data.pop('dynamics')
    plain = spec_from_dict(data, 'plain').build_model()  # nothing declared: every strategy
    assert strategies_for(plain) == ('greedy', 'lookahead', 'plan', 'value')


def test_the_value_grid_is_bounded_and_its_entries_checked(model):
    assert 'nodes; at most' in strategy_problem('value', model, config=ValueConfig(
        grid=('x:200', 'y:200', 'yaw:60')))
    with pytest.raises(ConfigError, match='neither one of'):
        ValueConfig(grid=('z:3',)).axes_for(model)
    with pytest.raises(ConfigError, match='name:cells or name:low:high:cells'):
        GridAxis.parse('w:1:2')
    assert GridAxis.parse('w:-1:1:3') == GridAxis('w', 3, -1.0, 1.0)


def test_where_the_model_knows_nothing_it_chooses_no_nudge(model):
    strategy = make_strategy('value', model, config=COARSE)
    known = np.array([2.0, 0.0, math.pi, 0.0, 0.0])
    assert strategy.choose(known, np.zeros(5)) is not None
    spun = np.array([2.0, 0.0, math.pi, 0.0, 2.4])  # a turn rate no drive reached
    assert strategy.choose(spun, np.zeros(5)) is None
    assert len(ACTIONS) == 5
