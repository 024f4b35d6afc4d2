"""The lander graph of ``selfstab demo``: sim bridge, policy, supervisor (and recorder).

    ros2 launch selfstab_ros sim_lander.launch.py model_path:=/path/lander_model.npz

sim_bridge (PyBullet lander, lock-step) -> state -> policy (the heuristic) -> nominal_cmd ->
supervisor (config/supervisor_lander.yaml: |x| <= lambda = 0.4, trigger paired) -> cmd ->
sim_bridge. ``model_path`` defaults to the shipped PyBullet lander model
(``config/models/lander_bullet_safety.npz``), the one ``selfstab demo`` gives its lander
supervisor (``sim_bridge.demo.lander_model``).
"""
# ruff: noqa: I001 -- isort takes ROS 2 `launch` for this directory (first party)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the launch description."""
    share = FindPackageShare('selfstab_ros')
    namespace = LaunchConfiguration('namespace')
    args = [
        DeclareLaunchArgument('namespace', default_value='', description='namespace of the graph'),
        DeclareLaunchArgument(
            'model_path',
            default_value=PathJoinSubstitution(
                [share, 'config', 'models', 'lander_bullet_safety.npz']),
            description='SafetyModel (.npz) of the lander'),
        DeclareLaunchArgument('nudge_period', default_value='8', description='nu'),
        DeclareLaunchArgument('perturb_prob', default_value='0.02',
                              description='perturbation probability per step'),
        DeclareLaunchArgument('seed', default_value='0'),
        DeclareLaunchArgument('max_episodes', default_value='0', description='0: run forever'),
        DeclareLaunchArgument('supervised', default_value='true',
                              description='false: the supervisor passes the nominal through'),
        DeclareLaunchArgument('record', default_value='false', description='record to MCAP'),
        DeclareLaunchArgument('output', default_value='selfstab_lander.mcap',
                              description='MCAP file of the recorder'),
    ]
    bridge = Node(
        package='selfstab_ros', executable='sim_bridge', name='sim_bridge', namespace=namespace,
        output='screen',
        parameters=[{
            'world': 'lander', 'lockstep': True, 'safe_x': 0.4,
            'perturb_prob': LaunchConfiguration('perturb_prob'),
            'seed': LaunchConfiguration('seed'),
            'max_episodes': LaunchConfiguration('max_episodes'),
            'wait_for_subscribers': 2,
        }])
    policy = Node(
        package='selfstab_ros', executable='policy', name='policy', namespace=namespace,
        output='screen', parameters=[{'world': 'lander', 'policy': 'heuristic'}])
    supervisor = Node(
        package='selfstab_ros', executable='supervisor', name='supervisor', namespace=namespace,
        output='screen',
        parameters=[
            PathJoinSubstitution([share, 'config', 'supervisor_lander.yaml']),
            {'trigger': 'paired', 'enabled': LaunchConfiguration('supervised'),
             'model_path': LaunchConfiguration('model_path'),
             'nudge_period': LaunchConfiguration('nudge_period')},
        ])
    recorder = Node(
        package='selfstab_ros', executable='recorder', name='recorder', namespace=namespace,
        output='screen', condition=IfCondition(LaunchConfiguration('record')),
        parameters=[{'output': LaunchConfiguration('output')}])
    return LaunchDescription(args + [bridge, policy, supervisor, recorder])
