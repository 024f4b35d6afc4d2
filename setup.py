"""ament_python build of selfstab_ros (the supervisor, the sim bridge and their tools)."""
import os
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'selfstab_ros'


def config_files():
    """Return a data_files entry per directory under config/: every file the commands read."""
    out = []
    for folder, _, files in sorted(os.walk('config')):
        paths = sorted(os.path.join(folder, f) for f in files)
        if paths:
            out.append((os.path.join('share', package_name, folder), paths))
    return out


HERE = Path(__file__).resolve().parent
#: the optional extras (selfstab_ros/extras.py): each one's pins are requirements-<extra>.txt
EXTRAS = ('sim', 'plots', 'dask', 'experiments')


def requirements(name):
    """Return the pinned requirements of ``requirements-<name>.txt``, its ``-r`` files included."""
    out = []
    for line in (HERE / f'requirements-{name}.txt').read_text(encoding='utf-8').splitlines():
        line = line.split('#', 1)[0].strip()
        if line.startswith('-r '):
            out += requirements(line[3:].strip()[len('requirements-'):-len('.txt')])
        elif line:
            out.append(line)
    return out


setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *config_files(),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    package_data={'': ['*.yaml', '*.txt']},
    # The runtime's dependencies come from package.xml (rosdep) or requirements-base.txt;
    # the extras are for pip (pip install '.[sim]') and name the same pins.
    install_requires=['setuptools'],
    extras_require={name: requirements(name) for name in EXTRAS},
    zip_safe=True,
    maintainer='selfstab_ros maintainers',
    maintainer_email='maintainers@selfstab-ros.dev',
    description='Runtime safety supervision of learned robot policies by self-stabilization.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'supervisor = selfstab_ros.ros.supervisor_node:main',
            'fleet = selfstab_ros.ros.fleet:main',
            'recorder = selfstab_ros.ros.recorder:main',
            'sim_bridge = sim_bridge.bridge_node:main',
            'policy = sim_bridge.policy_node:main',
            'selfstab = selfstab_ros.cli:main',
        ],
    },
)
