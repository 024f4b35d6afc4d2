"""Learning from logs equals learning online: a real supervisor run recorded to MCAP."""
import numpy as np

from selfstab_ros.cli.learn import main as learn_main
from selfstab_ros.cli.model import main as model_main
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.testing import RosHarness
from sim_bridge.holonomic_node import holonomic_stack, run_until_finished

PARAMS = 'config/supervisor_holonomic.yaml'


def test_offline_learning_equals_the_nodes_online_learning(tmp_path, capsys):
    empty = tmp_path / 'empty.npz'
    assert model_main(['init', 'config/holonomic_spec.yaml', '-o', str(empty)]) == 0
    log = tmp_path / 'drive.mcap'
    # Stale gaps are judged on the node's receive times online and on the recorder's log times
    # offline: a gap within a tick of a timeout could be judged differently. Long timeouts
    # keep gaps out, so this compares pairing, adapters and learning.
    params = tmp_path / 'params.yaml'
    params.write_text(open(PARAMS).read().replace('state_timeout: 0.5', 'state_timeout: 5.0')
                      .replace('nominal_timeout: 0.5', 'nominal_timeout: 5.0'))
    ros = RosHarness()
    try:
        nodes = holonomic_stack(ros, str(params), record=str(log), base={'max_steps': 250},
                                supervisor={'model_path': str(empty), 'learning': True,
                                            'enabled': False})
        run_until_finished(ros, nodes['base'])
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
    # no params file, no model, no topics: the log's ~/config says what the node ran
    assert learn_main([str(log), '-o', str(out), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert f'parameters of {log}: the supervisor config recorded in the log (/supervisor' in text
    assert f'learned into: {empty}' in text
    a, b = SafetyModel.load(tmp_path / 'online.npz'), SafetyModel.load(out)
    assert learned_online == 250 and a.omega.transitions.sum() == learned_online
    assert a.omega == b.omega
    assert np.array_equal(a.visited.states, b.visited.states)
    for name in ('states', 'actions', 'next_states'):
        assert np.array_equal(getattr(a.transitions, name), getattr(b.transitions, name))
    assert f'learned {learned_online} transitions from 1 log(s)' in text


def test_report_says_what_was_skipped(tmp_path):
    from selfstab_ros.core.spec import load_spec
    from selfstab_ros.offline.from_logs import LearnConfig, learn_logs
    from selfstab_ros.testing.drives import write_drive_log
    log = write_drive_log(tmp_path / 'faults.mcap', steps=100, seed=2, gap_after=(30, 60),
                          slow_at=(10, 11), bad_frame_at=(80,))
    model = load_spec('config/holonomic_spec.yaml').build_model()
    ticks = []
    model, report = learn_logs([log], PARAMS, model, LearnConfig('odom', 'cmd_vel_policy'),
                               progress=ticks.append)
    assert report.states == report.nominals == 100
    assert sum(ticks) == 200  # the progress bar advances once per message read
    assert report.stale_gaps == 2
    assert report.non_action == 2  # the two slow twists: near E/W/N/S, but none
    assert report.rejected == 1 and "frame_id 'map'" in next(iter(report.reasons))
    # 99 possible transitions; lost: 2 slow steps, 2 gaps, the bad frame and its successor
    assert report.learned == 99 - 2 - 2 - 2 == int(model.omega.transitions.sum())
    assert 'skipped: 2 stale gaps' in report.to_text()


def test_timer_trigger_learns_at_the_replayed_ticks(tmp_path):
    from selfstab_ros.core.spec import load_spec
    from selfstab_ros.offline.from_logs import LearnConfig, learn_logs
    from selfstab_ros.testing.drives import write_drive_log
    log = write_drive_log(tmp_path / 'd.mcap', steps=100, seed=3)
    params = tmp_path / 'timer.yaml'
    params.write_text(open(PARAMS).read().replace('trigger: paired', 'trigger: timer'))
    model, report = learn_logs([log], params, load_spec('config/holonomic_spec.yaml')
                               .build_model(), LearnConfig('odom', 'cmd_vel_policy'))
    # one state per 0.1 s and ticks at rate_hz 10 from the first message: about one each
    assert 90 <= report.steps <= 101 and report.learned == int(model.omega.transitions.sum())
    assert report.learned >= 95  # measured 98 of 99 steps


def test_missing_topic_and_bad_params_exit_2(tmp_path, capsys):
    from selfstab_ros.testing.drives import write_drive_log
    log = write_drive_log(tmp_path / 'd.mcap', steps=5)
    args = [str(log), '--spec', 'config/holonomic_spec.yaml', '-o', str(tmp_path / 'm.npz'),
            '--no-progress']
    assert learn_main([*args, '--params-file', PARAMS]) == 2
    assert "no state topic 'state'" in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text(open(PARAMS).read().replace("['E', 'W', 'N', 'S']", '[E, W, N, S]'))
    assert learn_main([*args, '--params-file', str(bad), '--state-topic', 'odom']) == 2
    assert 'actions[2] (line' in capsys.readouterr().err



def _as_dict(msg):
    """A ROS message as the nested dict mcap-ros2-support's writer takes."""
    if not hasattr(msg, 'get_fields_and_field_types'):
        return list(msg) if hasattr(msg, '__len__') and not isinstance(msg, str) else msg
    return {name: _as_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()}


def test_learns_from_mcap_written_by_another_tool(tmp_path):
    """mcap-ros2-support's own writer (its schemas, chunking, dict messages): the same model."""
    from geometry_msgs.msg import Twist
    from mcap_ros2.writer import Writer
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    from selfstab_ros.core.spec import load_spec
    from selfstab_ros.offline.from_logs import LearnConfig, learn_logs, open_log
    from selfstab_ros.recording.schemas import schema_text
    from selfstab_ros.testing.drives import write_drive_log

    ours = write_drive_log(tmp_path / 'ours.mcap', steps=60, seed=5)
    other = tmp_path / 'other.mcap'
    with open(other, 'wb') as fh:
        writer = Writer(fh)
        schemas = {t: writer.register_msgdef(t, schema_text(t))
                   for t in ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/Twist')}
        log = open_log(ours)
        for m in log.messages(['/odom', '/cmd_vel_policy']):
            cls, name = ((Odometry, 'nav_msgs/msg/Odometry') if m.topic == '/odom'
                         else (Twist, 'geometry_msgs/msg/Twist'))
            body = _as_dict(deserialize_message(m.data, cls))
            writer.write_message(m.topic, schemas[name], body, log_time=m.log_time,
                                 publish_time=m.publish_time)
        writer.finish()
    config = LearnConfig('odom', 'cmd_vel_policy')
    spec = load_spec('config/holonomic_spec.yaml')
    a, ra = learn_logs([ours], PARAMS, spec.build_model(), config)
    b, rb = learn_logs([other], PARAMS, spec.build_model(), config)
    assert ra.learned == rb.learned == 59 and rb.rejected == 0
    assert a.omega == b.omega and np.array_equal(a.visited.states, b.visited.states)


def test_params_must_quantize_as_the_spec_says(tmp_path):
    import pytest
    import yaml

    from selfstab_ros.core.errors import ConfigError
    from selfstab_ros.core.spec import load_spec
    from selfstab_ros.offline.from_logs import supervision_for
    data = yaml.safe_load(open('config/holonomic_spec.yaml'))
    data['quantization'] = {'cell_size': 0.25}
    (tmp_path / 'q.yaml').write_text(yaml.safe_dump(data))
    model = load_spec(tmp_path / 'q.yaml').build_model()
    with pytest.raises(ConfigError, match=r'state_cell_size \[\] / state_origin \[\] differ'):
        supervision_for(PARAMS, model)
    good = tmp_path / 'p.yaml'
    good.write_text(open(PARAMS).read().replace(
        'state_type: odometry', 'state_type: odometry\n    state_cell_size: [0.25]'))
    assert supervision_for(good, model).params.state_cell_size == (0.25,)


def test_learn_refuses_a_damaged_log_unless_allowed(tmp_path, capsys):
    from mcap.opcode import Opcode

    from selfstab_ros.recording.fuzz import record_starts
    from selfstab_ros.testing.drives import write_drive_log
    log = write_drive_log(tmp_path / 'd.mcap', steps=60, seed=4)
    data = bytearray(log.read_bytes())
    chunk = next(s for s in record_starts(bytes(data)) if data[s] == Opcode.CHUNK)
    data[chunk] = 0
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    args = ['--params-file', PARAMS, '--spec', 'config/holonomic_spec.yaml', '--state-topic',
            'odom', '--nominal-topic', 'cmd_vel_policy', '--no-progress']
    assert learn_main([str(bad), '-o', str(tmp_path / 'm.npz'), *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith('selfstab learn: error: ') and 'DAMAGED' in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / 'm.npz').exists()
    assert learn_main([str(log), '-o', str(tmp_path / 'm.npz'), *args]) == 0
    capsys.readouterr()
    # allowed: what is readable is learned, here nothing (the one chunk was the damaged one)
    assert learn_main([str(bad), '-o', str(tmp_path / 'm2.npz'), '--allow-damaged', *args]) == 1
    out = capsys.readouterr().out
    assert 'learned 0 transitions' in out and 'opcode 0x00 record' in out
    assert learn_main([str(log), '-o', str(tmp_path / 'm3.npz'), *args, '-p',
                       'rate_hz:=10']) == 2
    assert '-p rate_hz: 10 is an integer' in capsys.readouterr().err
