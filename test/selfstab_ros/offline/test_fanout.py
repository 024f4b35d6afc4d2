"""The Dask fan-out on a LocalCluster bound to 127.0.0.1 gives the serial run's model exactly."""
import numpy as np

from selfstab_ros.cli.learn import main as learn
from selfstab_ros.cli.whatif import main as whatif
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.spec import load_spec
from selfstab_ros.offline.fanout import dask_client, learn_on, whatif_on
from selfstab_ros.offline.from_logs import LearnConfig, learn_logs
from selfstab_ros.offline.whatif_many import totals as totals_of
from selfstab_ros.testing.drives import write_drive_log

PARAMS = 'config/supervisor_holonomic.yaml'


def test_fanout_gives_the_serial_model_and_the_commands_reach_a_scheduler(tmp_path, capsys):
    logs = [write_drive_log(tmp_path / f'drive{k}.mcap', steps=100, seed=k, executed=True,
                            shove_every=10 if k % 2 else 0) for k in range(4)]
    start = load_spec('config/holonomic_spec.yaml').build_model()
    config = LearnConfig('odom', 'cmd_vel_policy')
    serial, serial_report = learn_logs(logs, PARAMS, start, config)
    common = ['--params-file', PARAMS, '--state-topic', 'odom', '--nominal-topic',
              'cmd_vel_policy']
    with dask_client(workers=2) as client:
        address = client.scheduler.address
        workers = list(client.scheduler_info()['workers'])
        assert all(a.startswith('tcp://127.0.0.1:') for a in [address, *workers])
        assert len(workers) == 2
        fanned, report = learn_on(client, logs, PARAMS, start, config)
        reports = whatif_on(client, logs, serial, {
            'state_topic': 'odom', 'nominal_topic': 'cmd_vel_policy', 'cmd_topic': 'cmd_vel',
            'params_file': PARAMS})
        # the commands, against that running cluster (--scheduler)
        out = tmp_path / 'cli.npz'
        assert learn([*map(str, logs), *common, '--spec', 'config/holonomic_spec.yaml',
                      '-o', str(out), '--no-progress', '--scheduler', address]) == 0
        capsys.readouterr()
        assert whatif([*map(str, logs), *common, '--model', str(out), '--cmd-topic', 'cmd_vel',
                       '--scheduler', address]) == 0
        lines = capsys.readouterr().out.splitlines()
    assert fanned.omega == serial.omega
    assert np.array_equal(fanned.visited.states, serial.visited.states)
    assert fanned.header() == serial.header()
    assert report.learned == serial_report.learned == int(serial.omega.transitions.sum())
    assert report.logs == [str(p) for p in logs]
    cli = SafetyModel.load(out)
    assert cli.omega == serial.omega and np.array_equal(cli.visited.states, serial.visited.states)
    totals = {'totals': totals_of(reports)}
    assert len(reports) == 4 and totals['totals']['logs'] == 4
    assert totals['totals']['states'] == 4 * 100
    assert totals['totals']['started'] >= 1  # the shoved logs leave Z
    assert len(lines) == 5 and lines[-1].startswith('total over 4 logs: 400 states')
    t = totals['totals']
    assert lines[-1].endswith(f"recoveries {t['started']} started, {t['ended']} ended, "
                              f"{t['aborted']} aborted")

