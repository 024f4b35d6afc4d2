"""Test configuration: DDS on loopback, a ROS domain per run, the tiers, shared fixtures.

Fixtures: ``ros`` (a private rclpy context and executor, ``selfstab_ros.testing.RosHarness``),
``node_processes`` (node processes that are always stopped), and readers of figures and tables.
"""
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from selfstab_ros.ros.network import confine

ROOT = Path(__file__).resolve().parents[1]
TEST_ROOT = ROOT / 'test'

# Set before any test imports rclpy: discovery stays on this machine, and concurrent test runs
# (CI, a developer, a second checkout) never see each other's nodes.
# SELFSTAB_TEST_DOMAIN_ID is set too, so a benchmark or demo a test runs in this process stays
# in the run's domain (selfstab_ros.ros.network.BENCH_DOMAIN_ENV).


def _run_domain() -> int:
    """Return this test process's domain: the run's, shifted per pytest-xdist worker.

    The run's domain comes from ``SELFSTAB_TEST_DOMAIN_ID`` (the controller sets it for its
    workers), else the process id; worker ``gwK`` of ``W`` takes the domain ``K * 90 // W``
    further on in 10..99, so two workers never see each other's nodes.
    """
    domain = confine(env=('SELFSTAB_TEST_DOMAIN_ID',))
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
    if worker.startswith('gw') and worker[2:].isdigit() and count > 1:
        shift = int(worker[2:]) * 90 // count
        if shift:  # worker gw0 keeps the run's domain, whatever it is
            domain = confine(10 + (domain - 10 + shift) % 90)
    return domain


os.environ['SELFSTAB_TEST_DOMAIN_ID'] = str(_run_domain())

#: Each test file's tier (paths under test/): ``unit`` runs in this process only (rclpy nodes
#: with a private context included), each test well under a second on a quiet host, the tier
#: of ``make test-fast``; ``process`` starts processes (nodes, commands, a fresh interpreter);
#: ``slow`` takes seconds a test, whatever it starts (experiments, benchmarks, the demo,
#: builds, what-if and learning runs, load, fuzz and long property runs). ``make test`` runs
#: all three. test/test_tiers.py fails when a test file is in no tier or in two.
TIERS = {
    'unit': """
        selfstab_ros/cli/test_dispatch.py selfstab_ros/core/test_excursions.py
        selfstab_ros/core/test_model.py selfstab_ros/core/test_model_files.py
        selfstab_ros/core/test_npzfile.py selfstab_ros/core/test_omega.py
        selfstab_ros/core/test_planner.py selfstab_ros/core/test_planner_nominal.py
        selfstab_ros/core/test_planner_nominal_rules.py
        selfstab_ros/core/test_planner_policy_model.py selfstab_ros/core/test_recoverability.py
        selfstab_ros/core/test_recoverability_continuous.py
        selfstab_ros/core/test_regions_metrics.py selfstab_ros/core/test_spec.py
        selfstab_ros/core/test_stabilizer.py selfstab_ros/core/test_stabilizer_continuous.py
        selfstab_ros/core/test_state_changes.py selfstab_ros/core/test_strategies_nudge.py
        selfstab_ros/core/test_dynamics.py selfstab_ros/core/test_learning_pushes.py
        selfstab_ros/core/test_value_strategy.py sim_bridge/test_diffdrive_node.py
        selfstab_ros/core/test_dynamics_global.py selfstab_ros/core/test_faults.py
        selfstab_ros/core/test_shield.py selfstab_ros/supervisor/test_shield_params.py
        selfstab_ros/core/test_transitions.py selfstab_ros/core/test_visited.py
        selfstab_ros/learning/test_lander_dqn.py
        selfstab_ros/learning/test_lander_policy.py
        selfstab_ros/learning/test_lander_transitions.py selfstab_ros/learning/test_qlearning.py
        selfstab_ros/recording/test_bag.py selfstab_ros/recording/test_damage.py
        selfstab_ros/recording/test_playback.py selfstab_ros/recording/test_schemas.py
        selfstab_ros/recording/test_writer_reader.py selfstab_ros/recording/test_info.py
        selfstab_ros/ros/test_node_command.py selfstab_ros/offline/test_setup.py
        sim_bridge/test_layout.py
        selfstab_ros/ros/test_executors.py selfstab_ros/ros/test_fast_path.py
        selfstab_ros/ros/test_fleet.py selfstab_ros/ros/test_node_params.py
        selfstab_ros/ros/test_params.py selfstab_ros/ros/test_recorder_node.py
        selfstab_ros/ros/test_supervisor_node.py selfstab_ros/supervisor/test_adapters.py
        selfstab_ros/supervisor/test_adapters_contract.py selfstab_ros/supervisor/test_arbiter.py
        selfstab_ros/supervisor/test_arbiter_shortcut.py selfstab_ros/supervisor/test_cdr.py
        selfstab_ros/supervisor/test_metric_params.py selfstab_ros/supervisor/test_plan_params.py
        selfstab_ros/test_extras.py selfstab_ros/test_import_direction.py
        selfstab_ros/test_paramsfile.py selfstab_ros/tools/test_check.py
        selfstab_ros/tools/test_check_continuous.py selfstab_ros/tools/test_model_tool.py
        selfstab_ros/worlds/test_holonomic.py sim_bridge/test_bridge_node.py
        sim_bridge/test_demo_lander.py sim_bridge/test_demo_recording_summary.py
        sim_bridge/test_envs.py sim_bridge/test_holonomic_node.py sim_bridge/test_launch_files.py
        sim_bridge/test_maze.py sim_bridge/test_maze_env.py sim_bridge/test_session.py
        sim_bridge/test_start_gate.py sim_bridge/test_twin_eval_cli.py sim_bridge/test_worlds.py
        test_tiers.py
    """,
    'process': """
        selfstab_ros/cli/test_exit_codes.py selfstab_ros/core/test_core_is_pure.py
        selfstab_ros/recording/test_reindex.py selfstab_ros/ros/test_call.py
        selfstab_ros/ros/test_fleet_process.py selfstab_ros/ros/test_network.py
        selfstab_ros/ros/test_player.py selfstab_ros/ros/test_recorder_main.py
        selfstab_ros/ros/test_replay.py selfstab_ros/ros/test_supervisor_process.py
        selfstab_ros/test_resources.py selfstab_ros/ros/test_node_executables.py
        selfstab_ros/ros/test_supervisor_config.py selfstab_ros/supervisor/test_no_ros_messages.py
    """,
    'slow': """
        selfstab_ros/benchmarks/test_fleet_bench.py selfstab_ros/benchmarks/test_planner_bench.py
        selfstab_ros/cli/test_bench_commands.py selfstab_ros/cli/test_parsers_live_in_cli.py
        selfstab_ros/core/test_model_stateful.py
        selfstab_ros/experiments/test_holonomic_experiment.py
        selfstab_ros/experiments/test_lander_eval.py selfstab_ros/experiments/test_lander_fault.py
        selfstab_ros/experiments/test_lander_experiment.py
        selfstab_ros/experiments/test_lander_oracle.py
        selfstab_ros/experiments/test_maze_experiment.py selfstab_ros/experiments/test_pushes.py
        selfstab_ros/experiments/test_strategies_experiment.py
        selfstab_ros/learning/test_lander_omega.py selfstab_ros/offline/test_fanout.py
        selfstab_ros/offline/test_from_logs.py selfstab_ros/offline/test_whatif.py
        selfstab_ros/offline/test_whatif_agreement.py selfstab_ros/ros/test_hostile.py
        selfstab_ros/ros/test_recorder_process.py selfstab_ros/test_runtime_without_extras.py
        sim_bridge/test_demo.py sim_bridge/test_end_to_end.py
        sim_bridge/test_end_to_end_processes.py sim_bridge/test_holonomic_example.py
        sim_bridge/test_twin_parity.py test_packaging.py test_docs.py
        selfstab_ros/cli/test_convention.py selfstab_ros/cli/test_reference.py
        selfstab_ros/offline/test_whatif_foreign.py selfstab_ros/tools/test_check_calibration.py
        sim_bridge/test_diffdrive_example.py
    """,
}
#: Tests in another tier than their file's (a name matches the test and its parameters).
TIER_OF_TEST = {
    'selfstab_ros/cli/test_dispatch.py::test_help_lists_every_command_and_loads_no_command_module':
        'process',
    'selfstab_ros/cli/test_dispatch.py::'
    'test_python_dash_m_runs_the_command_line_and_says_its_version': 'process',
    'selfstab_ros/ros/test_fleet.py::'
    'test_executor_under_fleet_load_answers_every_state_then_watchdogs_stop': 'slow',
    'selfstab_ros/ros/test_node_params.py::'
    'test_main_exits_2_with_one_line_for_a_bad_layout_or_model_path': 'process',
    'selfstab_ros/ros/test_node_params.py::'
    'test_the_supervisor_exits_2_with_one_line_for_a_bad_metric_weight': 'process',
    'selfstab_ros/supervisor/test_adapters.py::'
    'test_adapters_and_parameter_schema_import_without_rclpy': 'process',
    'selfstab_ros/supervisor/test_arbiter.py::test_the_arbiter_and_its_setup_load_no_rclpy':
        'process',
    'selfstab_ros/supervisor/test_arbiter.py::TestArbiterMachine': 'slow',
    'selfstab_ros/core/test_stabilizer.py::test_field_recovers_wherever_a_path_exists': 'slow',
    'selfstab_ros/core/test_stabilizer.py::test_open_grid_recovers_in_exactly_d_z_steps': 'slow',
    'selfstab_ros/core/test_planner.py::test_plan_brings_the_shoved_robot_back_into_z': 'slow',
    'selfstab_ros/core/test_model_files.py::test_any_header_value_is_a_format_error_or_a_model':
        'slow',
    'selfstab_ros/core/test_npzfile.py::test_every_shipped_file_loads_the_values_numpy_reads':
        'slow',
    'selfstab_ros/tools/test_check_continuous.py::test_exit_codes': 'slow',
    'selfstab_ros/recording/test_bag.py::test_log_is_a_drop_in_for_the_what_if_over_a_split_bag':
        'slow',
    'selfstab_ros/recording/test_damage.py::test_fuzzed_copies_never_crash_hang_or_pass_as_complete':
        'slow',
    'selfstab_ros/learning/test_qlearning.py::'
    'test_training_walls_routes_around_them_and_trained_policy_is_optimal': 'slow',
    'sim_bridge/test_demo_lander.py::'
    'test_demo_prints_the_strategies_on_the_twin_of_the_deployed_graph': 'slow',
    'selfstab_ros/supervisor/test_arbiter_shortcut.py::TestShortcutTwins': 'slow',
    'selfstab_ros/supervisor/test_cdr.py::test_the_cdr_module_is_pure': 'process',
    'selfstab_ros/test_paramsfile.py::test_supervisor_executable_exits_2_with_one_line':
        'process',
}
TIER_OF_FILE = {path: tier for tier, paths in TIERS.items() for path in paths.split()}


def tier_of(nodeid: str) -> str | None:
    """Return the tier of a test (its node id relative to test/); None: its file has none."""
    for name, tier in TIER_OF_TEST.items():
        if nodeid == name or nodeid.startswith((f'{name}::', f'{name}[')):
            return tier
    return TIER_OF_FILE.get(nodeid.split('::')[0])


#: the files that hold unit tests: the others are not even imported for ``-m unit``
UNIT_FILES = ({p for p, tier in TIER_OF_FILE.items() if tier == 'unit'}
              | {name.split('::')[0] for name, tier in TIER_OF_TEST.items() if tier == 'unit'})


def pytest_ignore_collect(collection_path, config):
    """Skip importing a test file without unit tests when only the unit tier is asked for."""
    if (config.getoption('markexpr', '').strip() == 'unit' and collection_path.is_file()
            and collection_path.name.startswith('test_')):
        rel = collection_path.relative_to(TEST_ROOT).as_posix()
        if rel in TIER_OF_FILE and rel not in UNIT_FILES:
            return True
    return None


def pytest_collection_modifyitems(config, items):
    """Mark every test with its tier, so ``-m unit`` (make test-fast) selects the unit tier."""
    for item in items:
        rel = Path(item.path).relative_to(TEST_ROOT).as_posix()
        tier = tier_of(rel + item.nodeid[len(item.nodeid.split('::')[0]):])
        if tier is not None:
            item.add_marker(tier)


NETWORK = {k: os.environ[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                       'SELFSTAB_TEST_DOMAIN_ID')}
os.environ.setdefault('MPLBACKEND', 'Agg')


@pytest.fixture(autouse=True)
def _network_stays_the_runs():
    """Fail a test that leaves this process in another domain or discovery range.

    A command run in-process (a benchmark's ``main``) sets the domain in ``os.environ``; one that
    moved it once sent every later test to domain 197, where discovery fails now and then. The
    environment is put back either way, so one leak fails one test, not the rest of the run.
    """
    yield
    changed = {k: os.environ.get(k) for k, v in NETWORK.items() if os.environ.get(k) != v}
    os.environ.update(NETWORK)
    assert not changed, f'the test left the network environment changed: {changed}'


def read_png_size(path: Path) -> tuple[int, int]:
    """Return (width, height) in pixels from a PNG's IHDR chunk; fail when it is not a PNG."""
    head = Path(path).read_bytes()[:24]
    assert head[:8] == b'\x89PNG\r\n\x1a\n' and head[12:16] == b'IHDR', f'{path}: not a PNG'
    width, height = struct.unpack('>II', head[16:24])
    return width, height


@pytest.fixture
def png_size():
    """The figure checker: ``png_size(path) -> (width, height)`` read from the PNG header."""
    return read_png_size


def markdown_table(text: str, heading: str | None = None) -> list[list[str]]:
    """Return the cells of the first markdown table after ``heading`` (or in ``text``)."""
    lines = text.splitlines()
    start = 0 if heading is None else next(i for i, x in enumerate(lines) if x.startswith(heading))
    rows: list[list[str]] = []
    for line in lines[start:]:
        if line.startswith('|'):
            if not set(line) <= set('|-: '):
                rows.append([c.strip() for c in line.strip().strip('|').split('|')])
        elif rows:
            break
    return rows


@pytest.fixture
def table():
    """The table reader: ``table(text, heading=None) -> rows of cells`` of a markdown table."""
    return markdown_table


def theil_sen(x: np.ndarray, y: np.ndarray) -> float:
    """The median of the pairwise slopes of y over x: the trend, whatever a minority does."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    i, j = np.triu_indices(len(x), k=1)
    keep = x[j] != x[i]
    return float(np.median((y[j] - y[i])[keep] / (x[j] - x[i])[keep]))


@pytest.fixture
def trend():
    """The robust slope ``trend(x, y)`` (Theil-Sen) for timing checks on a loaded machine."""
    return theil_sen


class NodeProcesses:
    """The node processes of one test: ``python -m module --ros-args ...``, each logging to a
    file of the test's ``tmp_path`` (a full pipe would block it); all are stopped (Ctrl-C, then
    kill) when the test ends.

    A child inherits this process's environment (the run's ROS domain and discovery range),
    with ``env`` added over it.
    """

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.procs: list[subprocess.Popen] = []

    def start(self, module: str, args: list[str], name: str = 'node',
              env: dict[str, str] | None = None, cwd: Path = ROOT) -> subprocess.Popen:
        """Start ``module`` with ROS arguments ``args``; its output goes to ``<name>.log``."""
        log = self.tmp_path / f'{name}.log'
        with open(log, 'wb') as out:
            proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args],
                                    cwd=cwd, env={**os.environ, **(env or {})}, stdout=out,
                                    stderr=subprocess.STDOUT)
        proc.log = log
        self.procs.append(proc)
        return proc

    def logs(self) -> str:
        """The end of every log, for an assertion message."""
        return '\n'.join(f'--- {p.log.name}\n' + p.log.read_text(errors='replace')[-3000:]
                         for p in self.procs)

    def stop(self, proc: subprocess.Popen) -> int:
        """Interrupt ``proc`` like Ctrl-C (kill it after 15 s); return its exit code."""
        from selfstab_ros.testing import stop_process
        return stop_process(proc)

    def stop_all(self) -> list[int]:
        """Stop every process, in the order they started; return their exit codes."""
        return [self.stop(p) for p in self.procs]


@pytest.fixture
def node_processes(tmp_path):
    """Start node processes with ``node_processes.start(module, args, name)``; all stopped."""
    procs = NodeProcesses(tmp_path)
    try:
        yield procs
    finally:
        procs.stop_all()


@pytest.fixture
def ros():
    """A private rclpy context and executor (``RosHarness``); nodes added to it are destroyed."""
    from selfstab_ros.testing import RosHarness
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


def wait_until(predicate, timeout: float = 30.0, what: str = 'condition',
               poll: float = 0.02) -> None:
    """Return as soon as ``predicate()`` holds, asking every ``poll`` s; fail after ``timeout``.

    For conditions outside an rclpy executor (a file, a process); with one, spin it instead
    (``RosHarness.spin_until``).
    """
    import time
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(poll)


@pytest.fixture(name='wait_until')
def wait_until_fixture():
    """The wait on a condition: ``wait_until(predicate, timeout, what, poll)``."""
    return wait_until
