"""Learning from logs equals learning online: a real supervisor run recorded to MCAP."""
import numpy as np

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.testing import RosHarness
from selfstab_ros.tools.learn import main as learn_main
from selfstab_ros.tools.model import main as model_main
from sim_bridge.holonomic_node import holonomic_stack

PARAMS = 'config/supervisor_holonomic.yaml'


def test_offline_learning_equals_the_nodes_online_learning(tmp_path, capsys):
    empty = tmp_path / 'empty.npz'
    assert model_main(['init', 'config/holonomic_spec.yaml', '-o', str(empty)]) == 0
    log = tmp_path / 'drive.mcap'
    ros = RosHarness()
    try:
        nodes = holonomic_stack(ros, PARAMS, record=str(log), supervisor={
            'model_path': str(empty), 'learning': True, 'enabled': False})
        ros.spin_until(lambda: nodes['base'].steps >= 250, timeout=60, what='250 steps')
        online = nodes['supervisor'].arbiter
        summary = nodes['recorder'].close()
        assert summary.dropped == 0
        model = nodes['supervisor'].supervision.model
        model.save(tmp_path / 'online.npz')
        learned_online = online.learned
    finally:
        ros.close()
    out = tmp_path / 'offline.npz'
    capsys.readouterr()
    assert learn_main([str(log), '--params-file', PARAMS, '--model', str(empty), '-o', str(out),
                       '--state-topic', 'odom', '--nominal-topic', 'cmd_vel_policy',
                       '--no-progress']) == 0
    text = capsys.readouterr().out
    a, b = SafetyModel.load(tmp_path / 'online.npz'), SafetyModel.load(out)
    assert learned_online >= 240 and a.omega.transitions.sum() == learned_online
    assert a.omega == b.omega
    assert np.array_equal(a.visited.states, b.visited.states)
    assert f'learned {learned_online} transitions from 1 log(s)' in text


def test_report_says_what_was_skipped(tmp_path):
    from selfstab_ros.core.spec import load_spec
    from selfstab_ros.distributed.synthetic import write_drive_log
    from selfstab_ros.learning.from_logs import LearnConfig, learn_logs
    log = write_drive_log(tmp_path / 'faults.mcap', steps=100, seed=2, gap_after=(30, 60),
                          slow_at=(10, 11), bad_frame_at=(80,))
    model = load_spec('config/holonomic_spec.yaml').build_model()
    model, report = learn_logs([log], PARAMS, model, LearnConfig('odom', 'cmd_vel_policy'))
    assert report.states == report.nominals == 100
    assert report.stale_gaps == 2
    assert report.non_action == 2  # the two slow twists: near E/W/N/S, but none
    assert report.rejected == 1 and "frame_id 'map'" in next(iter(report.reasons))
    # 99 possible transitions; lost: 2 slow steps, 2 gaps, the bad frame and its successor
    assert report.learned == 99 - 2 - 2 - 2 == int(model.omega.transitions.sum())
    assert 'skipped: 2 stale gaps' in report.to_text()


def test_missing_topic_and_bad_params_exit_2(tmp_path, capsys):
    from selfstab_ros.distributed.synthetic import write_drive_log
    log = write_drive_log(tmp_path / 'd.mcap', steps=5)
    args = [str(log), '--spec', 'config/holonomic_spec.yaml', '-o', str(tmp_path / 'm.npz'),
            '--no-progress']
    assert learn_main([*args, '--params-file', PARAMS]) == 2
    assert "no state topic 'state'" in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text(open(PARAMS).read().replace("['E', 'W', 'N', 'S']", '[E, W, N, S]'))
    assert learn_main([*args, '--params-file', str(bad), '--state-topic', 'odom']) == 2
    assert 'actions[2] (line' in capsys.readouterr().err
