import sys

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
