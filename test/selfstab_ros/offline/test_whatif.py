"""Offline what-if over recorded runs: ours (synthetic, supervised) and rosbag2-written files."""
from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from selfstab_ros.cli.replay import main as replay_main
from selfstab_ros.cli.whatif import main as whatif_main
from selfstab_ros.core import ModelFormatError
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if
from selfstab_ros.testing.synthetic import grid_model, run_truth

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope='module')
def grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    d = tmp_path_factory.mktemp('grid')
    truth = run_truth(d / 'grid.mcap', seconds=40, rate=50, seed=3)
    return truth.path, grid_model(d / 'model.npz'), truth


def test_what_if_reproduces_the_recorded_supervisor(grid: tuple, tmp_path: Path,
                                                    png_size: Callable) -> None:
    path, model, truth = grid
    png = tmp_path / 'timeline.png'
    r = run_what_if(path, model, png=png)
    assert r.steps == truth.steps == 2000
    assert math.isclose(r.duration, (2000 - 1) / 50)
    # the parameters the simulated supervisor recorded: its every command is reproduced
    assert r.parameters_from.startswith('the supervisor config recorded in the log')
    assert (r.reproduced_cmds, r.recorded_cmds, r.disagreements) == (2000, 2000, [])
    assert int(r.would_override.sum()) == truth.overridden > 0
    assert r.recoveries['started'] == truth.recoveries_started > 0
    assert r.recoveries['ended'] == truth.recoveries_ended
    assert r.recorded_events['kinds']['started'] == truth.recoveries_started
    assert r.recoveries['mean_time'] == pytest.approx(r.recorded_events['mean_time'])
    assert r.interventions() and r.interventions()[0][2] >= 1
    # every overridden step carries the arbiter's kind and reason, counted per reason
    reasons = r.reasons()
    assert sum(x.steps for x in reasons) == truth.overridden
    assert {x.kind for x in reasons} <= {'action', 'stop', 'hold'}
    nudges = next(x for x in reasons if x.reason == 'stabilizing nudge')
    first = next(k for k in range(r.steps) if r.reason[k] == 'stabilizing nudge')
    assert nudges.first == pytest.approx(r.time[first])
    assert png_size(png) == (1100, 800)  # four panels, 11 x 8 in at 100 dpi
    text = r.to_text()
    assert 'recorded commands reproduced: 2000 of 2000' in text
    assert f'action (stabilizing nudge): {nudges.steps} steps, first at t=' in text


def test_what_if_other_settings_differ_and_cli_json(grid: tuple, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str],
                                                    png_size: Callable) -> None:
    path, model, _ = grid
    code = replay_main([str(path), '--what-if', str(model), '-p', 'nudge_period:=3', '--json',
                        '--png', str(tmp_path / 'p.png')])
    assert code == 0
    report = json.loads(capsys.readouterr().out)['logs'][0]
    assert report['states'] == 2000
    assert 'then -p nudge_period:=3' in report['parameters_from']
    # nu = 3 is not what was recorded; each command it does not reproduce says why
    assert report['recorded_commands_reproduced'] < report['recorded_commands'] == 2000
    assert all(d['reason'] and d['kind'] for d in report['disagreements'])
    assert len(report['overridden']) == report['overridden_steps']
    assert png_size(tmp_path / 'p.png') == (1100, 800)
    # replay --what-if is selfstab whatif: the same report
    assert whatif_main([str(path), '--model', str(model), '-p', 'nudge_period:=3',
                        '--json']) == 0
    assert json.loads(capsys.readouterr().out)['logs'][0] == report


def test_the_order_window_is_an_option_and_reported(grid: tuple, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    path, model, _ = grid
    assert whatif_main([str(path), '--model', str(model), '--order-window', '0.05',
                        '--json']) == 0
    assert json.loads(capsys.readouterr().out)['logs'][0]['order_window_s'] == 0.05
    for bad in ('-0.01', 'nan', 'inf', 'soon'):
        with pytest.raises(SystemExit) as exited:
            whatif_main([str(path), '--model', str(model), '--order-window', bad])
        assert exited.value.code == 2
        err = capsys.readouterr().err
        assert 'order-window' in err and len(err.strip().splitlines()) == 1
    with pytest.raises(ConfigError, match='order_window must be finite and >= 0'):
        run_what_if(path, model, WhatIfConfig(order_window=-1.0))


def test_what_if_on_truncated_recording(grid: tuple, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    path, model, _ = grid
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 2])
    r = run_what_if(cut, model, WhatIfConfig(allow_damaged=True))
    # the one data chunk is complete (the cut falls in the indexes after it): all states read
    assert r.steps == 2000 and r.reproduced_cmds == r.recorded_cmds == 2000
    assert any('truncated' in w for w in r.warnings)


def test_what_if_on_rosbag2_file_with_configured_topics(tmp_path: Path) -> None:
    """A file written by rosbags' rosbag2 writer: Odometry on another topic, no supervisor."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    Odometry = store.types['nav_msgs/msg/Odometry']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    PoseWC = store.types['geometry_msgs/msg/PoseWithCovariance']
    TwistWC = store.types['geometry_msgs/msg/TwistWithCovariance']
    Pose = store.types['geometry_msgs/msg/Pose']
    Point = store.types['geometry_msgs/msg/Point']
    Quat = store.types['geometry_msgs/msg/Quaternion']
    Twist = store.types['geometry_msgs/msg/Twist']
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    import numpy as np
    bag = tmp_path / 'bag'
    cells = [(10, 10)] * 5 + [(3, 10), (4, 10), (5, 10), (6, 10), (7, 10)] + [(25, 25)]
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/robot/odom', 'nav_msgs/msg/Odometry', typestore=store)
        for k, (r, c) in enumerate(cells):
            msg = Odometry(
                header=Header(stamp=Time(sec=k, nanosec=0), frame_id='map'),
                child_frame_id='base',
                pose=PoseWC(pose=Pose(position=Point(x=float(r), y=float(c), z=0.0),
                                      orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
                            covariance=np.zeros(36)),
                twist=TwistWC(twist=Twist(linear=Vector3(x=0.0, y=0.0, z=0.0),
                                          angular=Vector3(x=0.0, y=0.0, z=0.0)),
                              covariance=np.zeros(36)))
            w.write(conn, T0 + k * 20_000_000, store.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))
    (mcap_file,) = bag.glob('*.mcap')
    model = grid_model(tmp_path / 'model.npz')
    r = run_what_if(mcap_file, model, WhatIfConfig(state_topic='odom', overrides=(
        'state_fields:=[pose.pose.position.x, pose.pose.position.y]',)))  # unique suffix match
    assert r.steps == len(cells)
    assert 'with what the log tells: state_type odometry, trigger state' in r.parameters_from
    assert list(r.mode[:5]) == ['safe'] * 5
    assert r.mode[5] == 'nudge' and r.mode[-1] == 'stop'  # (25, 25) is outside L
    assert r.reason[-1] == 'illegitimate: L fails'
    assert r.recoveries['started'] == 1 and r.recoveries['ended'] == 1  # (6, 10) is safe
    assert r.recorded_cmds == 0
    assert any("no nominal topic 'nominal_cmd' recorded" in w for w in r.warnings)


def test_what_if_configuration_errors(grid: tuple, tmp_path: Path) -> None:
    path, model, _ = grid
    with pytest.raises(ConfigError, match='not in'):
        run_what_if(path, model, WhatIfConfig(state_topic='/nope'))
    # the node's rule: a Float64MultiArray's data is the state, fields are not used
    with pytest.raises(ConfigError, match='state_fields are not used'):
        run_what_if(path, model, WhatIfConfig(overrides=('state_fields:=[data, data]',)))
    with pytest.raises(ConfigError, match="unknown parameter 'stratgy'"):
        run_what_if(path, model, WhatIfConfig(overrides=('stratgy:=field',)))
    with pytest.raises(ModelFormatError):
        run_what_if(path, tmp_path / 'missing.npz')
    assert replay_main([str(path), '--what-if', str(tmp_path / 'missing.npz')]) == 2


def test_what_if_does_not_import_rclpy(grid: tuple) -> None:
    import subprocess
    path, model, _ = grid
    code = ('import sys; from selfstab_ros.offline.whatif import run_what_if; '
            f'run_what_if({str(path)!r}, {str(model)!r}); '
            'assert "rclpy" not in sys.modules, "rclpy imported"')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr


def test_what_if_matches_a_cmd_logged_before_its_inputs(tmp_path: Path) -> None:
    """The recorder's order across topics is not the node's: a cmd may be logged before the
    nominal it answered. Within order_window the what-if tries that order, and says so."""
    import yaml
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, Int32

    from selfstab_ros.recording.writer import McapWriter, WriterConfig
    model = grid_model(tmp_path / 'model.npz')
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'model_path': str(model), 'trigger': 'paired', 'strategy': 'greedy'}}}))
    w = McapWriter(tmp_path / 'inverted.mcap', WriterConfig(flush_interval=0.0))
    t_state = w.add_topic('/state', 'std_msgs/msg/Float64MultiArray')
    t_nom = w.add_topic('/nominal_cmd', 'std_msgs/msg/Int32')
    t_cmd = w.add_topic('/cmd', 'std_msgs/msg/Int32')
    cells = [(8, 8), (8, 9), (3, 9), (4, 9), (5, 9), (6, 9), (6, 10)]
    expected = [2, 2, 1, 1, 1, 2, 2]  # nominal E while safe; the nudges S from row 3
    for k, (cell, cmd) in enumerate(zip(cells, expected)):
        t = T0 + k * 20_000_000
        w.write(t_state, serialize_message(Float64MultiArray(data=[float(v) for v in cell])),
                t, t)
        if k % 2:  # every other cmd is logged 1 ms before its nominal
            w.write(t_cmd, serialize_message(Int32(data=cmd)), t + 1_000_000, t + 1_000_000)
            w.write(t_nom, serialize_message(Int32(data=2)), t + 2_000_000, t + 2_000_000)
        else:
            w.write(t_nom, serialize_message(Int32(data=2)), t + 1_000_000, t + 1_000_000)
            w.write(t_cmd, serialize_message(Int32(data=cmd)), t + 2_000_000, t + 2_000_000)
    w.close()
    r = run_what_if(tmp_path / 'inverted.mcap', None, WhatIfConfig(params_file=str(params)))
    assert r.order == 'log-time'  # this writer's publish times are its log times
    assert (r.matched_cmds, r.recorded_cmds, r.disagreements) == (7, 7, [])
    assert r.reordered_cmds == 3
    strict = run_what_if(tmp_path / 'inverted.mcap', None,
                         WhatIfConfig(params_file=str(params), order_window=0.0))
    assert strict.disagreements and all(d.reason for d in strict.disagreements)


def test_a_params_file_or_model_other_than_what_ran_is_reported(grid: tuple,
                                                                tmp_path: Path) -> None:
    """The log says what its supervisor ran: a params file that differs names the parameters,
    a model file that is not the one the supervisor loaded names both files."""
    import shutil

    import yaml
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from selfstab_ros.core import SafetyModel
    from selfstab_ros.recording.bag import open_log
    from selfstab_ros.recording.schemas import MessageSchema
    from selfstab_ros.recording.writer import McapWriter, WriterConfig
    from selfstab_ros.supervisor.config import SupervisorConfig, config_document, model_identity

    path, model, _ = grid
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'trigger': 'paired', 'strategy': 'field', 'state_timeout': 2.0}}}))
    r = run_what_if(path, model, WhatIfConfig(params_file=str(params)))
    assert r.parameters_from == f'the params file {params}'
    (warning,) = [w for w in r.warnings if 'differs from what' in w]
    assert "strategy 'field' (ran 'greedy')" in warning
    assert 'state_timeout 2.0 (ran 0.5)' in warning and 'trigger' not in warning

    # the same log, its config naming the model the supervisor loaded: another file is named
    ran = tmp_path / 'ran.npz'
    shutil.copy(model, ran)
    other = grid_model(tmp_path / 'other.npz')  # the same content, the same digest ...
    changed = tmp_path / 'changed.npz'
    m = SafetyModel.load(model)
    m.observe((8, 8), 0, (7, 8))  # ... and one more transition: another digest
    m.save(changed)
    log = open_log(path)
    out = tmp_path / 'named.mcap'
    w = McapWriter(out, WriterConfig(flush_interval=0.0))
    ids = {ch.topic: w.add_topic(ch.topic, MessageSchema(ch.type, ch.schema_text,
                                                         ch.metadata['topic_type_hash']))
           for ch in log.channels.values()}
    for m_ in log.messages():
        if m_.topic == '/supervisor/config':
            doc = SupervisorConfig.from_json(log.decoder(m_.topic)(m_.data).data)
            body = config_document(seq=0, stamp=doc.stamp, why=doc.why, node=doc.node,
                                   parameters={**doc.parameters, 'model_path': str(ran)},
                                   topics=doc.topics, model=model_identity(str(ran), m),
                                   learning=doc.learning)
            w.write(ids[m_.topic], serialize_message(String(data=body)), m_.log_time,
                    m_.publish_time)
        else:
            w.write(ids[m_.topic], m_.data, m_.log_time, m_.publish_time)
    w.close()
    same = run_what_if(out, other)
    assert not any('is not the one' in x for x in same.warnings)
    assert same.model_from == str(other)
    mismatch = run_what_if(out, changed)
    (warning,) = [x for x in mismatch.warnings if 'is not the one' in x]
    assert str(changed) in warning and str(ran) in warning
    # no model given: the one the supervisor loaded, found by its path
    assert run_what_if(out).model_from == str(ran)
