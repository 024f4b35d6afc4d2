"""supervisor/ and offline/ import no rclpy and no ROS message package, not even lazily.

The decision, its setup from parameters, reading its inputs, the what-if and learning from
logs run without ROS: messages come in as any object with the message's attributes (an rclpy
message in the node, one decoded from a log's schema offline). The check reads the source with
``ast`` (imports inside functions included); the last test shows it finds a lazy import.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
#: top-level packages of ROS: the client library and the message packages
ROS = ('rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'builtin_interfaces', 'std_msgs',
       'std_srvs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'diagnostic_msgs',
       'lifecycle_msgs', 'rcl_interfaces', 'rosgraph_msgs', 'unique_identifier_msgs')


def ros_imports(path: Path) -> list[str]:
    """Return every import of a ROS package in the file, at any depth."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ''] if isinstance(node, ast.ImportFrom) and not node.level
                 else [])
        found += [n for n in names if n.split('.')[0] in ROS]
    return found


@pytest.mark.parametrize('package', ['supervisor', 'offline'])
def test_the_package_imports_no_ros(package):
    files = sorted((ROOT / 'selfstab_ros' / package).glob('*.py'))
    assert files
    bad = {str(f.relative_to(ROOT)): ros_imports(f) for f in files if ros_imports(f)}
    assert bad == {}


def test_the_check_finds_a_lazy_import(tmp_path):
    module = tmp_path / 'm.py'
    module.write_text('def f():\n    from std_msgs.msg import Int32\n    import rclpy.node\n')
    assert ros_imports(module) == ['std_msgs.msg', 'rclpy.node']


def test_the_what_if_and_learning_run_without_loading_ros(tmp_path):
    code = (
        'import sys\n'
        'from selfstab_ros.offline import from_logs, whatif, feed, setup\n'
        'from selfstab_ros.supervisor import prepare, inputs, adapters, config\n'
        'sup = prepare.from_params_file("config/supervisor_lander.yaml")\n'
        f'loaded = sorted(m for m in sys.modules if m.split(".")[0] in {ROS!r})\n'
        'print("LOADED", loaded)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert 'LOADED []' in out.stdout, out.stdout
