"""The package builds with colcon and resolves as ``ros2 run selfstab_ros supervisor`` does."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ('supervisor', 'fleet', 'recorder', 'sim_bridge', 'policy', 'selfstab')


def test_package_xml_is_format_3_ament_python():
    package = parse_package(str(ROOT / 'package.xml'))
    assert package.package_format == 3
    assert package.name == 'selfstab_ros'
    assert package.get_build_type() == 'ament_python'
    exec_deps = {d.name for d in package.exec_depends}
    assert {'rclpy', 'std_msgs', 'geometry_msgs', 'nav_msgs', 'diagnostic_msgs',
            'std_srvs'} <= exec_deps
    assert package.maintainers and '@' in package.maintainers[0].email


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """Build the checkout with colcon in a fresh workspace; return the install directory."""
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'selfstab_ros'
    files = subprocess.run(['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split('\0')
    for name in filter(None, files):
        if not (ROOT / name).is_file():
            continue  # listed but deleted in the work tree
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, src / name)
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}:{os.environ["PATH"]}')
    result = subprocess.run(['colcon', 'build', '--base-paths', 'src'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws / 'install'


def in_sourced_shell(install: Path, command: str) -> subprocess.CompletedProcess:
    # Run outside the checkout so nothing is imported from the source tree by accident.
    script = f'source {install}/setup.bash && {command}'
    return subprocess.run(['bash', '-c', script], capture_output=True, text=True, timeout=120,
                          cwd=install.parent)


def test_ament_index_resolves_the_executables_like_ros2_run(colcon_install):
    # ros2 run: package prefix from the ament index, then <prefix>/lib/<package>/<executable>.
    probe = colcon_install.parent / 'probe.py'
    probe.write_text(
        'import os\nfrom ament_index_python.packages import get_package_prefix\n'
        'prefix = get_package_prefix("selfstab_ros")\nprint(prefix)\n'
        f'print(*[os.access(os.path.join(prefix, "lib", "selfstab_ros", e), os.X_OK) '
        f'for e in {EXECUTABLES!r}])\n')
    result = in_sourced_shell(colcon_install, f'{sys.executable} {probe}')
    assert result.returncode == 0, result.stderr
    prefix, access = result.stdout.split('\n')[:2]
    assert Path(prefix) == colcon_install / 'selfstab_ros'
    assert access.split() == ['True'] * len(EXECUTABLES)
    share = colcon_install / 'selfstab_ros' / 'share' / 'selfstab_ros'
    assert (share / 'package.xml').is_file()
    tracked = subprocess.run(['git', 'ls-files', 'config/*.yaml'], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    assert sorted(p.name for p in (share / 'config').glob('*.yaml')) == sorted(
        Path(t).name for t in tracked)


def test_installed_executable_runs_from_the_install_tree(colcon_install):
    exe = colcon_install / 'selfstab_ros' / 'lib' / 'selfstab_ros' / 'selfstab'
    result = in_sourced_shell(colcon_install, f'{exe} --help')
    assert result.returncode == 0, result.stderr
    assert 'usage: selfstab' in result.stdout
    where = in_sourced_shell(
        colcon_install, f'{sys.executable} -c "import selfstab_ros; print(selfstab_ros.__file__)"')
    assert where.stdout.strip().startswith(str(colcon_install)), where.stdout
