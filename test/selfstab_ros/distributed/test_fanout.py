"""The Dask fan-out on a LocalCluster bound to 127.0.0.1 gives the serial run's model exactly."""
import numpy as np

from selfstab_ros.core.spec import load_spec
from selfstab_ros.distributed.fanout import dask_client, learn_on, whatif_on
from selfstab_ros.distributed.synthetic import write_drive_log
from selfstab_ros.learning.from_logs import LearnConfig, learn_logs

PARAMS = 'config/supervisor_holonomic.yaml'


def test_fanout_learns_the_serial_model_and_fans_out_what_if(tmp_path):
    logs = [write_drive_log(tmp_path / f'drive{k}.mcap', steps=120, seed=k,
                            shove_every=10 if k % 2 else 0) for k in range(4)]
    start = load_spec('config/holonomic_spec.yaml').build_model()
    config = LearnConfig('odom', 'cmd_vel_policy')
    serial, serial_report = learn_logs(logs, PARAMS, start, config)
    with dask_client(workers=2) as client:
        addresses = [client.scheduler.address, *client.scheduler_info()['workers']]
        assert all(a.startswith('tcp://127.0.0.1:') for a in addresses), addresses
        fanned, report = learn_on(client, logs, PARAMS, start, config)
        whatif = whatif_on(client, logs, serial, {
            'state_topic': 'odom', 'nominal_topic': 'cmd_vel_policy', 'params_file': PARAMS})
    assert fanned.omega == serial.omega
    assert np.array_equal(fanned.visited.states, serial.visited.states)
    assert fanned.header() == serial.header()
    assert report.learned == serial_report.learned == int(serial.omega.transitions.sum())
    assert report.logs == [str(p) for p in logs]
    assert whatif['totals']['logs'] == 4 and whatif['totals']['states'] == 4 * 120
    assert whatif['totals']['started'] >= 1  # the shoved logs leave Z


def test_learn_and_whatif_commands_with_workers(tmp_path, capsys):
    from selfstab_ros.core.model import SafetyModel
    from selfstab_ros.tools.learn import main as learn
    from selfstab_ros.tools.whatif_many import main as whatif
    logs = [str(write_drive_log(tmp_path / f'd{k}.mcap', steps=80, seed=k, shove_every=10))
            for k in range(3)]
    common = ['--params-file', PARAMS, '--spec', 'config/holonomic_spec.yaml',
              '--state-topic', 'odom', '--nominal-topic', 'cmd_vel_policy', '--no-progress']
    assert learn([*logs, *common, '-o', str(tmp_path / 'serial.npz')]) == 0
    assert learn([*logs, *common, '-o', str(tmp_path / 'dask.npz'), '--workers', '2']) == 0
    a, b = SafetyModel.load(tmp_path / 'serial.npz'), SafetyModel.load(tmp_path / 'dask.npz')
    assert a.omega == b.omega and np.array_equal(a.visited.states, b.visited.states)
    capsys.readouterr()
    assert whatif([*logs, '--model', str(tmp_path / 'serial.npz'), '--params-file', PARAMS,
                   '--state-topic', 'odom', '--nominal-topic', 'cmd_vel_policy']) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 4 and out[-1].startswith('total over 3 logs: 240 states')
