"""The package builds with colcon and resolves as ``ros2 run selfstab_ros supervisor`` does."""
import json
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
    # The runtime's Python dependencies only (the extras come with pip): each the rosdep key of
    # a pin of requirements-base.txt.
    python = {d for d in exec_deps if d.startswith('python3-')}
    assert python == set(RUNTIME_KEYS), python
    base = (ROOT / 'requirements-base.txt').read_text().lower()
    assert all(f'\n{pin}==' in base for pin in RUNTIME_KEYS.values())


#: rosdep key of each Python package the runtime needs -> its pip name
RUNTIME_KEYS = {'python3-numpy': 'numpy', 'python3-scipy': 'scipy', 'python3-yaml': 'pyyaml',
                'python3-mcap-pip': 'mcap'}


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


#: Imported first by the installed run (PYTHONPATH): drops every sys.path entry that holds a
#: source tree's selfstab_ros (a checkout, or one a .pth file of the environment adds), so
#: nothing can come from a checkout, only from the install's site-packages.
GUARD = """import os, sys
site = os.environ['SELFSTAB_INSTALL_SITE']
sys.path[:] = [p for p in sys.path if p == site or not os.path.isfile(
    os.path.join(p or os.getcwd(), 'selfstab_ros', '__init__.py'))]
"""


def run_installed(install: Path, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run an installed executable with only the install's site-packages for our code."""
    prefix = install / 'selfstab_ros'
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    guard = cwd / 'guard'
    guard.mkdir(exist_ok=True)
    (guard / 'sitecustomize.py').write_text(GUARD)
    env = {k: v for k, v in os.environ.items()
           if k not in ('PYTHONPATH', 'SELFSTAB_DATA', 'AMENT_PREFIX_PATH')}
    env.update(PYTHONPATH=f'{guard}{os.pathsep}{site}', SELFSTAB_INSTALL_SITE=str(site),
               AMENT_PREFIX_PATH=str(prefix))
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd, env=env)


def test_the_installed_package_imports_from_the_install_and_finds_its_share(colcon_install,
                                                                         tmp_path):
    probe = ('import sys, selfstab_ros, sim_bridge; from selfstab_ros import resources; '
             'print(selfstab_ros.__file__); print(sim_bridge.__file__); '
             'print(resources.checkout_root()); print(resources.find("config/models")); '
             'import os; print([p for p in sys.path if os.path.isfile('
             'os.path.join(p or os.getcwd(), "selfstab_ros", "__init__.py"))])')
    result = run_installed(colcon_install, ['-c', probe], tmp_path)
    assert result.returncode == 0, result.stderr
    ours, bridge, checkout, models, on_path = result.stdout.split('\n')[:5]
    share = colcon_install / 'selfstab_ros' / 'share' / 'selfstab_ros'
    assert ours.startswith(str(colcon_install)) and bridge.startswith(str(colcon_install))
    assert checkout == 'None' and Path(models) == share / 'config' / 'models'
    site = next((colcon_install / 'selfstab_ros' / 'lib').glob('python3*/site-packages'))
    assert on_path == repr([str(site)])  # no checkout left on sys.path, only the install
    tracked = subprocess.run(['git', 'ls-files', 'config'], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    assert all((share / t).is_file() for t in tracked), 'setup.py must install all of config/'


def test_the_maze_experiment_and_the_check_run_from_the_install_tree(colcon_install, tmp_path):
    exe = colcon_install / 'selfstab_ros' / 'lib' / 'selfstab_ros' / 'selfstab'
    args = ['experiment', 'maze', '--quick', '--episodes', '20', '--layout', 'open',
            '--no-figures']
    installed = run_installed(colcon_install, [str(exe), *args, '--out', 'out'], tmp_path)
    assert installed.returncode == 0, installed.stderr
    # The same run from the checkout: the installed command reads the same shipped Q-table
    # and layout (through the lookup, from the share) and computes the same episodes.
    checkout = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', *args, '--out',
                               str(tmp_path / 'checkout_out')], capture_output=True, text=True,
                              timeout=300, cwd=ROOT)
    assert checkout.returncode == 0, checkout.stderr
    got = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    want = json.loads((tmp_path / 'checkout_out' / 'summary.json').read_text())
    assert set(got) == {'open/no_perturbations', 'open/rl_only', 'open/rl_ss_greedy',
                        'open/rl_ss_field'}
    for name, row in got.items():
        assert row['episodes'] == 20 and sum(row['outcomes'].values()) == 20
        assert {k: v for k, v in row.items() if k != 'seconds'} == {
            k: v for k, v in want[name].items() if k != 'seconds'}, name
    episodes = (tmp_path / 'out' / 'episodes.csv').read_text().splitlines()
    assert len(episodes) == 1 + 4 * 20
    assert 'recovery time == extent %' in (tmp_path / 'out' / 'results.md').read_text()

    model = colcon_install / 'selfstab_ros' / 'share' / 'selfstab_ros' / 'config' / 'models'
    check = run_installed(colcon_install, [str(exe), 'check', '--layout', 'walls',
                                           str(model / 'maze_walls_model.npz')], tmp_path)
    assert check.returncode == 0, check.stderr
    assert 'legitimate unsafe states: 300; recoverable: 300; unrecoverable: 0' in check.stdout
    assert 'recoverability condition (paper eq. 3): HOLDS' in check.stdout
