import sys

import pytest

from selfstab_ros.cli.check_continuous import main

sys.path.insert(0, 'test/selfstab_ros/core')
from test_recoverability_continuous import trained  # noqa: E402


def test_exit_codes(tmp_path, capsys):
    good = trained().save(tmp_path / 'good.npz')
    bad = trained(actions_seen=(0, 2, 3)).save(tmp_path / 'bad.npz')
    params = tmp_path / 'p.yaml'
    params.write_text("/**:\n  ros__parameters:\n    strategy: 'greedy'\n    nudge_period: 1\n")
    assert main([str(good), '--params-file', str(params), '--samples', '30',
                 '--predictor', 'omega']) == 0
    out = capsys.readouterr().out
    assert "strategy 'greedy'" in out and "model 'omega'" in out and 'HOLDS' in out
    # auto: the learned dynamics; the spec declares nothing, so outside the recorded states
    # nothing is known and the check does not claim recovery there
    assert main([str(good), '--params-file', str(params), '--samples', '30']) == 1
    out = capsys.readouterr().out
    assert "model 'local'" in out and 'not recovered (unknown)' in out
    assert 'record driving there' in out
    for predictor in ('omega', 'nearest'):
        assert main([str(bad), '--samples', '40', '--predictor', predictor]) == 1
        assert 'x above Z' in capsys.readouterr().out
    no_store = trained(transition_capacity=0).save(tmp_path / 'v.npz')
    assert main([str(no_store), '--predictor', 'nearest']) == 2
    assert 'needs the recorded transitions' in capsys.readouterr().err
    params.write_text('/**:\n  ros__parameters:\n    nudge_period: 1.5\n')
    assert main([str(good), '--params-file', str(params)]) == 2
    err = capsys.readouterr().err
    assert 'nudge_period (line 3): 1.5 is a double; the parameter is an integer' in err


def test_the_model_is_prepared_as_the_node_prepares_it(tmp_path, capsys):
    """The check's model is the node's: Z, metric_weights and -p overrides through prepare."""
    from selfstab_ros.tools.check_continuous import parse_rules, supervision_for

    model = trained()
    sup = supervision_for(model, None, parse_rules(['metric_weights:=[1.0, 0.0]',
                                                    'safe_low:=[-0.5, -0.5]',
                                                    'safe_high:=[0.5, 0.5]']))
    assert sup.model.metric.weights == (1.0, 0.0)
    assert sup.model.safe.low == (-0.5, -0.5) and sup.params.strategy == 'greedy'
    good = trained().save(tmp_path / 'good.npz')
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    metric_weights: [1.0, 1.0, 1.0]\n')
    assert main([str(good), '--params-file', str(params), '--samples', '10']) == 2
    assert 'metric_weights' in capsys.readouterr().err


def test_dash_p_overrides_the_params_file_as_ros2_run_does(tmp_path, capsys):
    good = trained().save(tmp_path / 'good.npz')
    params = tmp_path / 'p.yaml'
    params.write_text("/**:\n  ros__parameters:\n    strategy: 'greedy'\n")
    assert main([str(good), '--params-file', str(params), '-p', 'strategy:=lookahead',
                 '--samples', '10', '--predictor', 'omega']) == 0
    assert "strategy 'lookahead'" in capsys.readouterr().out
    assert main([str(good), '-p', 'nudge_period:=abc']) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and 'nudge_period' in err[0]
    assert main([str(good), '-p', 'strategy']) == 2
    assert 'name:=value' in capsys.readouterr().err


def test_recorded_starts_are_recorded_states_in_l_outside_z_without_repeats():
    import numpy as np

    from selfstab_ros.core.errors import ConfigError
    from selfstab_ros.core.recoverability_continuous import recorded_starts

    model = trained()  # its policy keeps well inside Z: nothing recorded outside
    with pytest.raises(ConfigError, match='nothing to start from'):
        recorded_starts(model, 5, 0)
    rng = np.random.default_rng(2)
    for s in rng.uniform(-3.5, 3.5, size=(200, 2)):  # some outside Z, some outside L too
        model.observe(s, 0, s + np.array([0.1, 0.0]))
    pool = model.transitions.states
    outside = model.legitimate.contains_many(pool) & ~model.safe.contains_many(pool)
    starts, how = recorded_starts(model, 25, seed=3)
    assert len(starts) == 25 and len({tuple(s) for s in starts}) == 25
    assert all(any(np.array_equal(s, p) for p in pool[outside]) for s in starts)
    assert how == f'25 of the {outside.sum()} recorded transitions in L outside Z (of {len(pool)})'
    every, _ = recorded_starts(model, 10 ** 6, seed=3)  # at most what there is
    assert len(every) == outside.sum()


def test_the_lander_check_from_recorded_starts_plans_on_the_shields_model(capsys):
    """The shipped lander files: the shield's global model, starts where the lander has been."""
    from selfstab_ros import resources

    model = str(resources.find('config/models/lander_gym_safety.npz'))
    params = str(resources.find('config/supervisor_lander.yaml'))
    code = main([model, '--params-file', params, '--starts', 'recorded', '--samples', '6',
                 '--max-steps', '120'])
    out = capsys.readouterr().out
    assert code in (0, 1)
    assert 'started from 6 legitimate unsafe states' in out
    assert 'recorded transitions in L outside Z' in out
    assert "strategy 'shield' on the learned one-step model 'global'" in out
    assert 'recovered: ' in out
    with pytest.raises(SystemExit) as exc:
        main([model, '--params-file', params, '--starts', 'everywhere'])
    assert exc.value.code == 2 and 'invalid choice' in capsys.readouterr().err
