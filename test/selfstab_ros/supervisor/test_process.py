"""The supervisor across processes: ``python -m selfstab_ros.supervisor.node --ros-args ...``."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.testing import (
    GRID_MOVES,
    RosHarness,
    maze_like_model,
    spin_executor_until,
    start_node_process,
    stop_process,
)

ROOT = Path(__file__).resolve().parents[3]
GRID_YAML = ROOT / 'config' / 'supervisor_grid.yaml'
MOVES = GRID_MOVES  # N S E W; N decreases the row
STOP = -1
TIMEOUT = 30.0


def start(args: list[str], tmp_path: Path) -> subprocess.Popen:
    """Start the supervisor process; its output goes to a file (a full pipe would block it)."""
    return start_node_process('selfstab_ros.supervisor.node', args, tmp_path / 'supervisor.log',
                              cwd=ROOT)


@pytest.fixture
def ros():
    harness = RosHarness()
    node = harness.add(Node('process_harness', namespace='proc_robot', context=harness.context))
    try:
        yield node, harness.executor
    finally:
        harness.close()


def spin_until(executor, predicate, timeout=TIMEOUT, what='condition'):
    return spin_executor_until(executor, predicate, timeout, what)


@pytest.mark.parametrize('executor_kind', ['single_threaded', 'events'])
def test_supervisor_process_recovers_a_point_robot_and_exits_cleanly(ros, tmp_path,
                                                                     executor_kind):
    node, executor = ros
    model = maze_like_model(tmp_path / 'grid.npz')
    proc = start(['--params-file', str(GRID_YAML), '-p', f'model_path:={model}',
                  '-p', f'executor:={executor_kind}',
                  '-p', 'trigger:=paired', '-p', 'state_timeout:=1.0',
                  '-p', 'nominal_timeout:=1.0', '-p', 'rate_hz:=20.0',
                  '-r', '__ns:=/proc_robot'], tmp_path)
    try:
        state_pub = node.create_publisher(Float64MultiArray, 'state', 10)
        nominal_pub = node.create_publisher(Int32, 'nominal_cmd', 10)
        cmds: list[int] = []
        node.create_subscription(Int32, 'cmd', lambda m: cmds.append(m.data), 100)
        spin_until(executor, lambda: state_pub.get_subscription_count() > 0
                   and nominal_pub.get_subscription_count() > 0
                   and node.count_publishers('/proc_robot/cmd') > 0, what='discovery')
        # Before any input (or before activation) the watchdog publishes the stop command.
        spin_until(executor, lambda: STOP in cmds, what='stop before input')

        def send(nominal: int, cell) -> int:
            n = len(cmds)
            nominal_pub.publish(Int32(data=nominal))
            state_pub.publish(Float64MultiArray(data=[float(v) for v in cell]))
            spin_until(executor, lambda: len(cmds) > n, what='a cmd')
            return cmds[n]

        # Pair up: a watchdog stop may still be in flight for the first pair.
        spin_until(executor, lambda: send(2, (8, 8)) == 2, what='first passthrough')
        assert send(3, (9, 9)) == 3
        cell = (2, 3)
        out = []
        for _ in range(20):
            out.append(send(0, cell))
            if out[-1] == 0:
                break
            dr, dc = MOVES.get(out[-1], (0, 0))
            cell = (cell[0] + dr, cell[1] + dc)
        assert 6 <= cell[0] <= 15 and 6 <= cell[1] <= 15, (cell, out)
        assert len(out) == 8 and out[-1] == 0  # 7 nudges for an extent of 7, then the nominal
        assert send(1, (0, 4)) == STOP  # illegitimate
        # Silence: the watchdog keeps the robot stopped.
        n = len(cmds)
        spin_until(executor, lambda: cmds[n:].count(STOP) >= 3, what='watchdog stops')
    finally:
        code = stop_process(proc)
    log = proc.log.read_text()  # type: ignore[attr-defined]
    assert code == 0, log
    assert 'Traceback' not in log, log
    assert 'stop: stale state' in log or 'stale' in log, log


def test_supervisor_process_refuses_an_out_of_range_parameter(tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    proc = start(['--params-file', str(GRID_YAML), '-p', f'model_path:={model}',
                  '-p', 'nudge_period:=0'], tmp_path)
    try:
        code = proc.wait(timeout=TIMEOUT)
    finally:
        stop_process(proc)
    log = proc.log.read_text()  # type: ignore[attr-defined]
    assert code == 2, log
    assert 'nudge_period' in log and 'Traceback' not in log, log
