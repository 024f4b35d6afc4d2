"""The fleet process: three robots from config/fleet_grid.yaml, each supervised over DDS."""
from __future__ import annotations

import json
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import SetBool

from selfstab_ros.ros.call import await_answer
from selfstab_ros.testing import (
    maze_like_model,
    spin_executor_until,
)

ROOT = Path(__file__).resolve().parents[3]
FLEET_YAML = ROOT / 'config' / 'fleet_grid.yaml'
STOP = -1
TIMEOUT = 30.0
ROBOTS = ('r0', 'r1', 'r2')


class Robot:
    """The robot side of one supervisor: state and nominal out, cmd and events in."""

    def __init__(self, node: Node, ns: str) -> None:
        self.ns = ns
        self.state_pub = node.create_publisher(Float64MultiArray, f'/{ns}/state', 10)
        self.nominal_pub = node.create_publisher(Int32, f'/{ns}/nominal_cmd', 10)
        self.cmds: list[int] = []
        self.events: list[dict] = []
        node.create_subscription(Int32, f'/{ns}/cmd', lambda m: self.cmds.append(m.data), 100)
        node.create_subscription(String, f'/{ns}/supervisor_events',
                                 lambda m: self.events.append(json.loads(m.data)), 100)
        self.enable = node.create_client(SetBool, f'/{ns}/supervisor/enable')

    def send(self, nominal: int, state) -> None:
        self.nominal_pub.publish(Int32(data=nominal))
        self.state_pub.publish(Float64MultiArray(data=[float(v) for v in state]))


def spin_until(executor, predicate, timeout=TIMEOUT, what='condition'):
    return spin_executor_until(executor, predicate, timeout, what)


def answer(executor, robot: Robot, nominal: int, state, expected: int) -> None:
    """Send until the latest cmd is ``expected`` (a watchdog stop may still be in flight)."""
    deadline = time.monotonic() + TIMEOUT
    while True:
        before = len(robot.cmds)
        robot.send(nominal, state)
        spin_until(executor, lambda: len(robot.cmds) > before,  # noqa: B023 -- called here
                   what=f'a cmd on {robot.ns}')
        if robot.cmds[-1] == expected:
            return
        if time.monotonic() > deadline:
            raise AssertionError(f'{robot.ns}: cmds {robot.cmds[-10:]}, expected {expected}')


def test_fleet_process_supervises_each_robot_on_its_own(ros, node_processes, tmp_path):
    node = ros.add(Node('fleet_harness', context=ros.context))
    executor = ros.executor
    model = maze_like_model(tmp_path / 'grid.npz')
    proc = node_processes.start('selfstab_ros.ros.fleet', [
        '--params-file', str(FLEET_YAML), '-p', f'model_path:={model}'], 'fleet')
    try:
        robots = {ns: Robot(node, ns) for ns in ROBOTS}
        diagnostics: set[str] = set()
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.update(
            s.name.split(':')[0] for s in m.status), 100)
        spin_until(executor, lambda: all(
            r.state_pub.get_subscription_count() > 0 and r.nominal_pub.get_subscription_count()
            > 0 and node.count_publishers(f'/{r.ns}/cmd') > 0 for r in robots.values()),
            what='discovery of three robots')
        r0, r1, r2 = robots['r0'], robots['r1'], robots['r2']
        # Safe: the nominal passes through, on each robot its own.
        answer(executor, r0, 2, (8, 8), 2)
        answer(executor, r1, 3, (9, 9), 3)
        # Out of Z, still in L: r0 is nudged back (E from column 3) while r1 stays nominal.
        answer(executor, r0, 3, (8, 3), 2)
        answer(executor, r1, 0, (9, 9), 0)
        # One robot's bad input (a 3-vector for a 2-D model) stops that robot only.
        n1 = len(r1.events)
        answer(executor, r1, 0, (9, 9, 9), STOP)
        spin_until(executor, lambda: any(e['kind'] == 'rejected' for e in r1.events[n1:]),
                   what='the rejection event of r1')
        answer(executor, r0, 1, (10, 10), 1)
        assert not any(e['kind'] == 'rejected' for e in r0.events)
        # r2 has its own section (timer trigger at 20 Hz): it publishes without being asked.
        answer(executor, r2, 2, (8, 8), 2)
        n2 = len(r2.cmds)
        spin_until(executor, lambda: len(r2.cmds) >= n2 + 5, what='r2 timer cmds')
        # Silence on r1 (stale state): its watchdog stops it; r0 goes on answering.
        n1 = len(r1.cmds)
        spin_until(executor, lambda: r1.cmds[n1:].count(STOP) >= 2, what='r1 watchdog stops')
        answer(executor, r0, 3, (9, 9), 3)
        # Each robot's services answer, under its own name.
        assert r1.enable.wait_for_service(timeout_sec=TIMEOUT)
        # the fleet is another process: an answer lost after discovery is asked for again
        reply = await_answer(r1.enable, SetBool.Request(data=False),
                             lambda: executor.spin_once(timeout_sec=0.05),
                             time.monotonic() + TIMEOUT)
        assert reply is not None and reply.success, 'the /r1/supervisor/enable answer'
        answer(executor, r1, 1, (0, 4), 1)  # disabled: even an illegitimate state passes
        answer(executor, r0, 1, (0, 4), STOP)  # r0 is still enabled
        spin_until(executor, lambda: {f'/{ns}/supervisor' for ns in ROBOTS} <= diagnostics,
                   what='diagnostics of every robot')
    finally:
        code = node_processes.stop(proc)
    log = proc.log.read_text()
    assert code == 0, log
    assert 'Traceback' not in log, log
    assert '3 robots (/r0, /r1, /r2) on the events executor' in log, log


def test_fleet_process_names_the_robot_of_a_bad_parameter(node_processes, tmp_path):
    params = tmp_path / 'fleet.yaml'
    params.write_text(FLEET_YAML.read_text() + '/r1/supervisor:\n  ros__parameters:\n'
                      '    strategy: nonsense\n')
    proc = node_processes.start('selfstab_ros.ros.fleet', ['--params-file', str(params)],
                                'fleet')
    code = proc.wait(timeout=TIMEOUT)
    log = proc.log.read_text()
    assert code == 2, log
    assert '/r1/supervisor' in log and 'strategy' in log and 'Traceback' not in log, log
