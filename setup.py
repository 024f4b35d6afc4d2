"""ament_python build of selfstab_ros (the supervisor, the sim bridge and their tools)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'selfstab_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.txt')),
        ('share/' + package_name + '/config/models', glob('config/models/*')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    package_data={'': ['*.yaml', '*.txt']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='selfstab_ros maintainers',
    maintainer_email='maintainers@selfstab-ros.dev',
    description='Runtime safety supervision of learned robot policies by self-stabilization.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'supervisor = selfstab_ros.supervisor.node:main',
            'recorder = selfstab_ros.recorder_node:main',
            'sim_bridge = sim_bridge.bridge_node:main',
            'policy = sim_bridge.policy_node:main',
            'selfstab = selfstab_ros.cli:main',
        ],
    },
)
