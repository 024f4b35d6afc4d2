"""The supervisor says what it runs on ~/config: real node, real DDS, a late subscriber."""
from __future__ import annotations

from pathlib import Path

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from selfstab_ros import __version__
from selfstab_ros.ros.supervisor_node import CONFIG_QOS, SupervisorNode
from selfstab_ros.supervisor.config import SupervisorConfig, file_digest
from selfstab_ros.testing import RosHarness, maze_like_model

ROOT = Path(__file__).resolve().parents[3]


def test_config_is_latched_and_follows_every_change(tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    saved = tmp_path / 'saved.npz'
    ros = RosHarness()
    try:
        sup = ros.add(SupervisorNode(context=ros.context, namespace='/robot7', cli_args=[
            '--ros-args', '--params-file', str(ROOT / 'config' / 'supervisor_grid.yaml'),
            '-p', f'model_path:={model}', '-p', 'trigger:=paired', '-p',
            f'save_path:={saved}', '-r', 'state:=/robot7/odom_cells']))
        ros.spin_until(lambda: sup.active, what='autostart')
        # subscribed only after activation: the latched document still arrives
        probe = ros.add(Node('probe', context=ros.context))
        docs: list[SupervisorConfig] = []
        probe.create_subscription(String, '/robot7/supervisor/config',
                                  lambda m: docs.append(SupervisorConfig.from_json(m.data)),
                                  CONFIG_QOS)
        ros.spin_until(lambda: docs, what='the latched config')
        first = docs[-1]
        assert first.why == 'activated' and first.node == '/robot7/supervisor'
        assert first.package_version == __version__
        assert first.parameters['trigger'] == 'paired'
        assert first.parameters['strategy'] == sup.params.strategy == 'field'
        assert first.parameters['commands.stop'] == -1  # the commands.* values too
        assert first.parameters['qos.cmd.depth'] == sup.params.qos['cmd'].depth
        assert first.topics['state'] == '/robot7/odom_cells'  # as remapped
        assert first.topics['cmd'] == '/robot7/cmd'
        assert first.model is not None
        assert first.model['path'] == str(model)
        assert first.model['digest'] == file_digest(model)
        assert first.model['format_version'] == 2
        assert first.model['psi'] == len(sup.model.visited)
        assert first.model['transitions'] == int(sup.model.omega.transitions.sum())
        assert first.model_check(model) == ''
        assert 'is not the one /robot7/supervisor ran' in first.model_check(
            maze_like_model(tmp_path / 'other.npz', learned=False))

        assert sup.set_parameters([Parameter('strategy', value='greedy')])[0].successful
        ros.spin_until(lambda: docs[-1].parameters['strategy'] == 'greedy', what='a new config')
        assert docs[-1].why == 'parameters'
        assert sup.set_parameters([Parameter('learning', value=True)])[0].successful
        ros.spin_until(lambda: docs[-1].learning.get('learning') is True, what='learning on')

        client = probe.create_client(Trigger, '/robot7/supervisor/save_model')
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        ros.spin_until(future.done, what='save_model')
        assert future.result().success
        ros.spin_until(lambda: docs[-1].why == 'saved', what='the saved config')
        assert docs[-1].learning['saved'] == str(saved)
    finally:
        ros.close()


def test_every_robot_of_a_fleet_says_what_it_runs(tmp_path):
    from selfstab_ros.ros.fleet import Fleet
    model = maze_like_model(tmp_path / 'grid.npz')
    ros = RosHarness()
    fleet = None
    try:
        fleet = Fleet(ros.context, robots=['r0', 'r1'], robot_overrides={
            '/r0': [Parameter('model_path', value=str(model)),
                    Parameter('strategy', value='greedy')],
            '/r1': [Parameter('model_path', value=str(model)),
                    Parameter('strategy', value='field')]})
        for node in fleet.nodes():
            ros.add(node)
        ros.spin_until(lambda: all(r.active for r in fleet.robots.values()), what='active')
        probe = ros.add(Node('probe', context=ros.context))
        docs: dict[str, SupervisorConfig] = {}
        for ns in ('r0', 'r1'):
            probe.create_subscription(
                String, f'/{ns}/supervisor/config',
                lambda m, ns=ns: docs.__setitem__(ns, SupervisorConfig.from_json(m.data)),
                CONFIG_QOS)
        ros.spin_until(lambda: len(docs) == 2, what='both configs')
        assert docs['r0'].node == '/r0/supervisor' and docs['r1'].node == '/r1/supervisor'
        assert docs['r0'].parameters['strategy'] == 'greedy'
        assert docs['r1'].parameters['strategy'] == 'field'
        assert docs['r0'].topics['state'] == '/r0/state'
        assert docs['r1'].model['digest'] == file_digest(model)
    finally:
        ros.close()
