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
        """Stop every process, last started first; return their exit codes in start order."""
        return [self.stop(p) for p in reversed(self.procs)][::-1]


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
