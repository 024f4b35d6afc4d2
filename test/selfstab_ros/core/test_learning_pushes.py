"""The learning step is not fooled by its logs: pushes left out, angles wrapped."""
import math

import numpy as np

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.spec import load_spec
from selfstab_ros.worlds.diffdrive import LEFT, DiffDriveWorld, WaypointPolicy

SPEC = 'config/diffdrive_spec.yaml'


def shadow_drive(model, steps, seed=1, shove_every=0):
    """The policy drives, shoved every ``shove_every`` steps and restarted when it leaves L.

    Returns, per transition, whether the world jumped (a shove or a restart) and whether the
    model's learning step judged it a push.
    """
    world = DiffDriveWorld()
    s = world.reset(seed=seed)
    policy = WaypointPolicy(seed)
    rng = np.random.default_rng(seed)
    jumped, judged = [], []
    for t in range(steps):
        a = policy.choose(s)
        s2 = world.step_action(a)
        jump = False
        if shove_every and (t + 1) % shove_every == 0:
            s2, jump = world.shove(), True
        if max(abs(s2[0]), abs(s2[1])) > 3.0:
            s2, jump = world.reset(state=np.array([*rng.uniform(-0.5, 0.5, 2), s2[2], 0, 0])), True
        jumped.append(jump)
        judged.append(model.learn_step(s, a, s2).push)
        s = s2
    return np.array(jumped), np.array(judged)


def test_every_shove_and_restart_is_left_out_and_no_drive_step_is():
    for every in (200, 50, 0):
        model = load_spec(SPEC).build_model()
        jumped, judged = shadow_drive(model, 4000, shove_every=every)
        assert np.array_equal(jumped, judged), every
        assert model.pushes == jumped.sum() and len(model.transitions) == 4000 - jumped.sum()
        assert int(model.omega.transitions.sum()) == 4000 - jumped.sum()
        # nothing in the store moved farther than a base does in one step
        assert np.abs(model.transitions.deltas[:, :2]).max() < 0.06


def test_without_the_dynamics_key_no_push_is_left_out():
    spec = load_spec(SPEC)
    data = dict(spec.data)
    data.pop('dynamics')
    from selfstab_ros.core.spec import spec_from_dict
    model = spec_from_dict(data, 'no-dynamics').build_model()
    jumped, judged = shadow_drive(model, 1000, shove_every=200)
    assert jumped.sum() >= 5 and not judged.any() and model.pushes == 0
    assert len(model.transitions) == 1000


def test_turns_across_pi_are_learned_as_turns():
    model = load_spec(SPEC).build_model()
    s = np.array([0.0, 0.0, 3.0, 0.0, 1.0])
    for _ in range(300):  # turning left in place, round and round
        s2 = s.copy()
        s2[2] = (s[2] + 0.1 + math.pi) % (2 * math.pi) - math.pi
        assert not model.learn_step(s, LEFT, s2).push
        s = s2
    mean = model.omega.mean_change(LEFT)
    assert mean is not None and abs(mean[2] - 0.1) < 1e-9


def test_the_pushes_left_out_are_saved_and_merged(tmp_path):
    model = load_spec(SPEC).build_model()
    first = shadow_drive(model, 1000, shove_every=100)[0].sum()
    assert model.pushes == first >= 10
    back = SafetyModel.load(model.save(tmp_path / 'm.npz'))
    assert back.pushes == first and back.spec['dynamics']['depends_on'] == ['v', 'w']
    other = load_spec(SPEC).build_model()
    second = shadow_drive(other, 500, seed=2, shove_every=100)[0].sum()
    assert back.merge(other).pushes == first + second
