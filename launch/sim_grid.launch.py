"""The grid robot graph of ``selfstab demo``: sim bridge, policy, supervisor (and recorder).

    ros2 launch selfstab_ros sim_grid.launch.py layout:=walls perturb_prob:=0.05 record:=true

sim_bridge (PyBullet, lock-step) -> state -> policy (maze Q-table) -> nominal_cmd ->
supervisor (config/supervisor_grid.yaml, trigger paired) -> cmd -> sim_bridge. Set
``supervised:=false`` for the RL-only baseline (the supervisor passes the nominal through).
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
    layout = LaunchConfiguration('layout')
    namespace = LaunchConfiguration('namespace')
    args = [
        DeclareLaunchArgument('layout', default_value='open', description='open or walls'),
        DeclareLaunchArgument('namespace', default_value='', description='namespace of the graph'),
        DeclareLaunchArgument('perturb_prob', default_value='0.05',
                              description='perturbation probability per step'),
        DeclareLaunchArgument('perturb_kind', default_value='impulse',
                              description='impulse or displacement'),
        DeclareLaunchArgument('seed', default_value='0'),
        DeclareLaunchArgument('max_episodes', default_value='0', description='0: run forever'),
        DeclareLaunchArgument('supervised', default_value='true',
                              description='false: the supervisor passes the nominal through'),
        DeclareLaunchArgument('record', default_value='false', description='record to MCAP'),
        DeclareLaunchArgument('output', default_value='selfstab_grid.mcap',
                              description='MCAP file of the recorder'),
    ]
    bridge = Node(
        package='selfstab_ros', executable='sim_bridge', name='sim_bridge', namespace=namespace,
        output='screen',
        parameters=[{
            'world': 'maze', 'layout': layout, 'lockstep': True,
            'perturb_prob': LaunchConfiguration('perturb_prob'),
            'perturb_kind': LaunchConfiguration('perturb_kind'),
            'seed': LaunchConfiguration('seed'),
            'max_episodes': LaunchConfiguration('max_episodes'),
            'wait_for_subscribers': 2,
        }])
    policy = Node(
        package='selfstab_ros', executable='policy', name='policy', namespace=namespace,
        output='screen',
        parameters=[{'world': 'maze', 'layout': layout, 'seed': LaunchConfiguration('seed')}])
    supervisor = Node(
        package='selfstab_ros', executable='supervisor', name='supervisor', namespace=namespace,
        output='screen',
        parameters=[
            PathJoinSubstitution([share, 'config', 'supervisor_grid.yaml']),
            {'trigger': 'paired', 'enabled': LaunchConfiguration('supervised'),
             'model_path': PathJoinSubstitution(
                 [share, 'config', 'models', ['maze_', layout, '_model.npz']])},
        ])
    recorder = Node(
        package='selfstab_ros', executable='recorder', name='recorder', namespace=namespace,
        output='screen', condition=IfCondition(LaunchConfiguration('record')),
        parameters=[{'output': LaunchConfiguration('output')}])
    return LaunchDescription(args + [bridge, policy, supervisor, recorder])
