import sys

from selfstab_ros.cli.check_continuous import main

sys.path.insert(0, 'test/selfstab_ros/core')
from test_recoverability_continuous import trained  # noqa: E402


def test_exit_codes(tmp_path, capsys):
    good = trained().save(tmp_path / 'good.npz')
    bad = trained(actions_seen=(0, 2, 3)).save(tmp_path / 'bad.npz')
    params = tmp_path / 'p.yaml'
    params.write_text("/**:\n  ros__parameters:\n    strategy: 'greedy'\n    nudge_period: 1\n")
    assert main([str(good), '--params-file', str(params), '--samples', '30']) == 0
    out = capsys.readouterr().out
    assert "strategy 'greedy'" in out and "model 'omega'" in out and 'HOLDS' in out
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
    """metric_weights reach the check through the node's prepare_model: a bad one is refused."""
    from selfstab_ros.tools.check_continuous import model_values

    lander = model_values('config/supervisor_lander.yaml', {})
    assert lander == ('model', (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    good = trained().save(tmp_path / 'good.npz')
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    metric_weights: [1.0, 1.0, 1.0]\n')
    assert main([str(good), '--params-file', str(params), '--samples', '10']) == 2
    assert 'metric_weights' in capsys.readouterr().err
