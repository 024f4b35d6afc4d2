"""The check predicts deployment: its recovery share against the world's from the same starts.

For each worked example the check runs the node's own decision rule (built from the example's
params file by ``supervisor/prepare.py``) on the model; the same rule then drives the example's
world from the check's own starts. The shares agree within 10 percentage points and the check
is never above the world by more; where the model knows nothing the check does not say HOLDS
while the world fails.
"""
import numpy as np
import pytest

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.spec import load_spec
from selfstab_ros.experiments import diffdrive
from selfstab_ros.testing.drives import DIRECTIONS, Wanderer
from selfstab_ros.tools.check import simulate_grid_model
from selfstab_ros.tools.check_continuous import check_model, supervision_for
from selfstab_ros.worlds.holonomic import HolonomicWorld
from selfstab_ros.worlds.maze import load_layout

TOLERANCE = 0.10


def assert_calibrated(report, world_back):
    """The check's share within 10 points of the world's, never above by more; per start too."""
    check = np.array([o.recovered for o in report.outcomes])
    world = np.asarray(world_back, dtype=bool)
    assert len(check) == len(world)
    assert abs(check.mean() - world.mean()) <= TOLERANCE, (check.mean(), world.mean())
    assert (check & ~world).mean() <= TOLERANCE  # starts the check passes and the world fails
    if report.holds:
        assert world.all()


# --- grid: the maze with walls -----------------------------------------------------------

@pytest.mark.parametrize('strategy', ['field', 'greedy'])
def test_grid_check_predicts_the_maze(strategy):
    model = SafetyModel.load('config/models/maze_walls_model.npz')
    overrides = {'strategy': strategy, 'trigger': 'state'}
    report = simulate_grid_model(model, 'walls', params_file='config/supervisor_grid.yaml',
                                 overrides=overrides)
    layout = load_layout('walls')
    sup = supervision_for(model, 'config/supervisor_grid.yaml', overrides)
    arbiter = sup.new_arbiter()
    back = []
    for start in report.outcomes:
        cell = tuple(int(v) for v in start.start)
        arbiter.reset()
        for _ in range(200):
            if layout.is_safe(cell) or not layout.in_grid(cell):
                break
            command = arbiter.step(np.asarray(cell, dtype=np.float64), None)
            action = sup.command_value(command)  # the Int32 the node publishes (-1: stop)
            cell = layout.move(cell, action) if action >= 0 else cell
        back.append(layout.is_safe(cell))
    assert_calibrated(report, back)
    assert report.share == (1.0 if strategy == 'field' else report.share)
    if strategy == 'greedy':
        assert report.share < 0.5  # it stalls at walls the BFS search routes around


# --- holonomic: the first onboarding example ---------------------------------------------

HOLONOMIC = 'config/supervisor_holonomic.yaml'
NAMES = list(DIRECTIONS)


def holonomic_model(steps=600, seed=1):
    """The example's drive (the Wanderer inside Z) learned through the node's arbiter."""
    model = load_spec('config/holonomic_spec.yaml').build_model()
    sup = supervision_for(model, HOLONOMIC, {'enabled': False, 'learning': True})
    arbiter = sup.new_arbiter()
    world = HolonomicWorld()
    s = world.reset(seed=seed)
    policy = Wanderer(seed)
    for _ in range(steps + 1):
        action = NAMES.index(policy.choose(float(s[0]), float(s[1])))
        twist = sup.command_value(arbiter.step(s[:2], action, payload=action))
        s = world.step(np.array([twist[0], twist[1]]))
    return model


def test_holonomic_check_predicts_the_robot():
    model = holonomic_model()
    report = check_model(model, params_file=HOLONOMIC, samples=100, seed=3)
    sup = supervision_for(model, HOLONOMIC)
    arbiter = sup.new_arbiter()
    back = []
    for i, out in enumerate(report.outcomes):
        world = HolonomicWorld()
        s = world.reset(state=np.array([*out.start, 0.0, 0.0]))
        policy = Wanderer(100 + i)
        arbiter.reset()
        for _ in range(200):
            if max(abs(s[0]), abs(s[1])) <= 1.0 or max(abs(s[0]), abs(s[1])) > 3.0:
                break
            action = NAMES.index(policy.choose(float(s[0]), float(s[1])))
            twist = sup.command_value(arbiter.step(s[:2], action, payload=action))
            s = world.step(np.array([twist[0], twist[1]]))
        back.append(max(abs(s[0]), abs(s[1])) <= 1.0)
    assert_calibrated(report, back)
    assert report.share >= 0.9


# --- diff-drive: the second onboarding example -------------------------------------------

@pytest.fixture(scope='module')
def diffdrive_models():
    with_dynamics = diffdrive.load_spec_data(diffdrive.SPEC)
    shadow = diffdrive.learn_model(with_dynamics, 3000, 1, 200)[0]
    inside = diffdrive.learn_model(with_dynamics, 3000, 1, 0)[0]
    plain = diffdrive.learn_model(diffdrive.load_spec_data(diffdrive.SPEC, dynamics=False),
                                  3000, 1, 200)[0]
    return shadow, inside, plain


def diffdrive_case(model, strategy, samples=40):
    params = diffdrive._params_path()
    report = check_model(model, params_file=params, samples=samples, seed=2,
                         overrides={'strategy': strategy})
    sup = supervision_for(model, params, {'strategy': strategy})
    starts = np.array([o.start for o in report.outcomes])
    world = diffdrive.deploy_from_starts(sup, starts)
    return report, world


def test_diffdrive_check_predicts_the_base(diffdrive_models):
    shadow = diffdrive_models[0]
    report, world = diffdrive_case(shadow, 'value')
    assert_calibrated(report, world.back)
    assert report.share >= 0.9 and world.bad_commands == 0


def test_diffdrive_check_of_a_drive_inside_z_never_holds_where_the_base_fails(
        diffdrive_models):
    inside = diffdrive_models[1]
    params = diffdrive._params_path()
    sup = supervision_for(inside, params, {'strategy': 'value'})
    shoves = diffdrive.deploy_shoves(sup, 12)
    # from where the shoves landed: turn rates beyond anything this drive recorded
    report = check_model(inside, params_file=params, overrides={'strategy': 'value'},
                         starts=np.array(shoves.landings))
    check = np.array([o.recovered for o in report.outcomes])
    assert check.mean() <= np.mean(shoves.back) + TOLERANCE
    assert not (report.holds and not all(shoves.back))
    assert report.failures.get('unknown', 0) > 0 and report.missing
    assert 'record driving there' in report.to_text()


def test_diffdrive_check_without_dynamics_is_not_optimistic(diffdrive_models):
    plain = diffdrive_models[2]
    report, world = diffdrive_case(plain, 'plan', samples=30)
    check = np.array([o.recovered for o in report.outcomes])
    assert check.mean() <= np.mean(world.back) + TOLERANCE
    assert not report.holds
