"""The supervisor across processes: ``python -m selfstab_ros.ros.supervisor_node ...``."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.testing import (
    GRID_MOVES,
    LockStep,
    maze_like_model,
    spin_executor_until,
    wait_until_active,
)

ROOT = Path(__file__).resolve().parents[3]
GRID_YAML = ROOT / 'config' / 'supervisor_grid.yaml'
MOVES = GRID_MOVES  # N S E W; N decreases the row
STOP = -1
TIMEOUT = 30.0


SUPERVISOR = 'selfstab_ros.ros.supervisor_node'


def spin_until(executor, predicate, timeout=TIMEOUT, what='condition'):
    return spin_executor_until(executor, predicate, timeout, what)


def in_z(cell) -> bool:
    """Z of ``maze_like_model``: rows and columns 6..15."""
    return 6 <= cell[0] <= 15 and 6 <= cell[1] <= 15


def grid_state(cell) -> Float64MultiArray:
    return Float64MultiArray(data=[float(v) for v in cell])


@pytest.mark.parametrize('executor_kind', ['single_threaded', 'events'])
def test_supervisor_process_recovers_a_point_robot_and_exits_cleanly(ros, node_processes,
                                                                     tmp_path, executor_kind):
    node = ros.add(Node('process_harness', namespace='proc_robot', context=ros.context))
    executor = ros.executor
    model = maze_like_model(tmp_path / 'grid.npz')
    # Timeouts of 3 s: the watchdog must not stop between two pairs of a stalled test process
    # (a stop ends the recovery); the silence at the end still ends in its stops.
    proc = node_processes.start(SUPERVISOR, [
        '--params-file', str(GRID_YAML), '-p', f'model_path:={model}',
        '-p', f'executor:={executor_kind}', '-p', 'trigger:=paired', '-p', 'state_timeout:=3.0',
        '-p', 'nominal_timeout:=3.0', '-p', 'rate_hz:=20.0', '-r', '__ns:=/proc_robot'],
        'supervisor')
    try:
        state_pub = node.create_publisher(Float64MultiArray, 'state', 10)
        nominal_pub = node.create_publisher(Int32, 'nominal_cmd', 10)
        cmds: list[int] = []
        events: list[dict] = []
        node.create_subscription(Int32, 'cmd', lambda m: cmds.append(m.data), 100)
        node.create_subscription(String, 'supervisor_events',
                                 lambda m: events.append(json.loads(m.data)), 100)
        spin_until(executor, lambda: state_pub.get_subscription_count() > 0
                   and nominal_pub.get_subscription_count() > 0
                   and node.count_publishers('/proc_robot/cmd') > 0
                   and node.count_publishers('/proc_robot/supervisor_events') > 0,
                   what='discovery')
        # Before any input (or before activation) the watchdog publishes the stop command;
        # pairs are sent once the node supervises (an unconfigured one drops input).
        spin_until(executor, lambda: STOP in cmds, what='stop before input')
        wait_until_active(node, executor, '/proc_robot/supervisor', TIMEOUT)
        lock = LockStep(executor, state_pub, nominal_pub, cmds, timeout=TIMEOUT)

        def send(nominal: int, cell) -> int:
            return lock.send(grid_state(cell), Int32(data=nominal))

        lock.sync(grid_state((8, 8)), Int32(data=2), 2)  # earlier stops have all arrived
        assert send(3, (9, 9)) == 3
        # A push to (2, 3), extent 7 from Z. The robot moves by each nudge until it is back in
        # Z by its own position; the supervisor's events say when the recovery began and ended
        # (a nudge and the nominal can be the same value: the nominal here is N = 0).
        cell = (2, 3)
        nudges = []
        while not in_z(cell) and len(nudges) < 20:
            nudges.append(send(0, cell))
            assert nudges[-1] in MOVES, (cell, nudges)  # an action, not the stop
            dr, dc = MOVES[nudges[-1]]
            cell = (cell[0] + dr, cell[1] + dc)
        assert in_z(cell) and len(nudges) == 7, (cell, nudges)  # one unit move per step
        assert send(0, cell) == 0  # back in Z: the nominal (N) again, not a nudge:
        spin_until(executor, lambda: any(e['kind'] == 'ended' for e in events),
                   what='the recovery ended event')
        started = [e for e in events if e['kind'] == 'started']
        ended = [e for e in events if e['kind'] == 'ended']
        assert len(started) == len(ended) == 1, events
        assert started[0]['extent'] == 7 and ended[0]['nudges'] == 7, events
        assert ended[0]['steps'] == 7, events
        assert send(1, (0, 4)) == STOP  # illegitimate
        # Silence: the watchdog keeps the robot stopped.
        n = len(cmds)
        spin_until(executor, lambda: cmds[n:].count(STOP) >= 3, what='watchdog stops')
    finally:
        code = node_processes.stop(proc)
    log = proc.log.read_text()
    assert code == 0, log
    assert 'Traceback' not in log, log
    assert 'stop: stale state' in log or 'stale' in log, log


def test_supervisor_process_refuses_an_out_of_range_parameter(node_processes, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    proc = node_processes.start(SUPERVISOR, ['--params-file', str(GRID_YAML), '-p',
                                             f'model_path:={model}', '-p', 'nudge_period:=0'],
                                'supervisor')
    code = proc.wait(timeout=TIMEOUT)
    log = proc.log.read_text()
    assert code == 2, log
    assert 'nudge_period' in log and 'Traceback' not in log, log
