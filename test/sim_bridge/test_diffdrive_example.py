"""The diff-drive example on real nodes: learning online equals learning the log, pushes and all;
the worked example from spec to deployment."""
import numpy as np

from selfstab_ros.cli.learn import main as learn_main
from selfstab_ros.cli.model import main as model_main
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.testing import RosHarness
from sim_bridge.diffdrive_example import run_example, shove_outcomes
from sim_bridge.diffdrive_node import diffdrive_stack
from sim_bridge.holonomic_node import run_until_finished

PARAMS = 'config/supervisor_diffdrive.yaml'


def test_the_nodes_online_learning_leaves_out_the_same_pushes_as_selfstab_learn(tmp_path, capsys):
    empty = tmp_path / 'empty.npz'
    assert model_main(['init', 'config/diffdrive_spec.yaml', '-o', str(empty)]) == 0
    log = tmp_path / 'drive.mcap'
    params = tmp_path / 'params.yaml'  # long timeouts: gaps are judged on other clocks offline
    params.write_text(open(PARAMS).read().replace('state_timeout: 0.5', 'state_timeout: 5.0')
                      .replace('nominal_timeout: 0.5', 'nominal_timeout: 5.0'))
    ros = RosHarness()
    try:
        nodes = diffdrive_stack(ros, str(params), record=str(log),
                                base={'max_steps': 400, 'shove_every': 40},
                                supervisor={'model_path': str(empty), 'learning': True,
                                            'enabled': False})
        run_until_finished(ros, nodes['base'])
        assert nodes['recorder'].close().dropped == 0
        nodes['supervisor'].supervision.model.save(tmp_path / 'online.npz')
    finally:
        ros.close()
    out = tmp_path / 'offline.npz'
    capsys.readouterr()
    assert learn_main([str(log), '--params-file', str(params), '--model', str(empty), '-o',
                       str(out), '--state-topic', 'odom', '--nominal-topic', 'cmd_vel_policy',
                       '--no-progress']) == 0
    text = capsys.readouterr().out
    a, b = SafetyModel.load(tmp_path / 'online.npz'), SafetyModel.load(out)
    shoves = shove_outcomes(log).shoves
    assert shoves == 10 and a.pushes == b.pushes >= shoves
    assert a.omega == b.omega and np.array_equal(a.visited.states, b.visited.states)
    for name in ('states', 'actions', 'next_states'):
        assert np.array_equal(getattr(a.transitions, name), getattr(b.transitions, name))
    assert f'left out {b.pushes} pushes' in text and "coverage of Z's surroundings" in text


def test_worked_example_from_spec_to_deployment(tmp_path):
    f = run_example(tmp_path, drive_steps=1500, shoves=3, shove_every=150, check_samples=30)
    assert f['drive']['dropped'] == 0 and f['learn']['pushes'] >= f['drive']['shoves']['shoves']
    assert f['check']['share'] >= 0.9
    sup, unsup = f['supervised']['shoves'], f['unsupervised']['shoves']
    assert sup['shoves'] == unsup['shoves'] == 3
    assert sup['back'] == 3 and sup['left_yard'] == 0 and sup['bad_commands'] == 0
    assert unsup['bad_commands'] == 0 and unsup['back'] + unsup['left_yard'] <= 3
    w = f['whatif']
    assert w['recorded_commands_reproduced'] >= 0.98 * w['recorded_commands'] > 0
