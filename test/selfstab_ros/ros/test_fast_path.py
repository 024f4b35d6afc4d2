"""The fast path (raw CDR in, pre-serialized cmd out) decides and publishes as the message path.

Two real supervisors over DDS read the same state and nominal topics, one with
``fast_path: auto`` and one with ``disabled``; a robot side drives them through safe steps, a push
out of Z and its recovery, malformed states and unknown actions. Their cmds and events must be
identical. Then raw hostile bytes (truncated, wrong lengths, huge dims, NaN) on a fast-path
supervisor's topics: each is a rejection with a stop, never an exception, and it keeps going.
"""
from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import pytest
from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.ros.supervisor_node import SupervisorNode
from selfstab_ros.testing import (
    GRID_MOVES,
    GRID_TWISTS,
    RosHarness,
    maze_like_model,
    twist_params_file,
)

ROOT = Path(__file__).resolve().parents[3]
GRID_YAML = ROOT / 'config' / 'supervisor_grid.yaml'
TWISTS = dict(enumerate(GRID_TWISTS.values()))  # action index -> (linear.x, angular.z)


class Robot:
    """Publishes state and nominal on shared topics; records the cmds and events of each side."""

    def __init__(self, ros: RosHarness, sides: tuple[str, ...], twist: bool) -> None:
        self.node = ros.add(Node('fast_path_robot', namespace='/shared', context=ros.context))
        self.twist = twist
        cls = Twist if twist else Int32
        self.state_pub = self.node.create_publisher(Float64MultiArray, 'state', 100)
        self.nominal_pub = self.node.create_publisher(cls, 'nominal_cmd', 100)
        self.cmds: dict[str, list] = {s: [] for s in sides}
        self.events: dict[str, list] = {s: [] for s in sides}
        for side in sides:
            self.node.create_subscription(cls, f'/{side}/cmd', self.cmds[side].append, 1000)
            self.node.create_subscription(
                String, f'/{side}/supervisor_events',
                lambda m, s=side: self.events[s].append(json.loads(m.data)), 1000)

    def nominal(self, action: int) -> None:
        if not self.twist:
            self.nominal_pub.publish(Int32(data=action))
            return
        msg = Twist()
        msg.linear.x, msg.angular.z = TWISTS.get(action, (9.0, 9.0))
        self.nominal_pub.publish(msg)

    def value(self, cmd) -> object:
        if not self.twist:
            return cmd.data
        return (cmd.linear.x, cmd.linear.y, cmd.linear.z,
                cmd.angular.x, cmd.angular.y, cmd.angular.z)


def supervisor(ros: RosHarness, model: Path, side: str, fast_path: str,
               yaml: Path = GRID_YAML) -> SupervisorNode:
    args = ['--ros-args', '--params-file', str(yaml),
            '-r', 'state:=/shared/state', '-r', 'nominal_cmd:=/shared/nominal_cmd']
    params = {'model_path': str(model), 'trigger': 'state', 'state_timeout': 30.0,
              'nominal_timeout': 30.0, 'rate_hz': 1.0, 'fast_path': fast_path}
    return ros.add(SupervisorNode(namespace=f'/{side}', context=ros.context, cli_args=args,
                                  parameter_overrides=[Parameter(k, value=v)
                                                       for k, v in params.items()]))


@pytest.fixture
def ros():
    r = RosHarness()
    try:
        yield r
    finally:
        r.close()


def settle(ros: RosHarness, robot: Robot, sides, n_cmds: int) -> None:
    ros.spin_until(lambda: all(len(robot.cmds[s]) >= n_cmds for s in sides), 20.0,
                   f'{n_cmds} cmds on each side')


def wait_for_nominal(ros: RosHarness, sups, before) -> None:
    """Spin until every supervisor holds a nominal newer than ``before`` (one per node)."""
    ros.spin_until(lambda: all(s.arbiter.nominal_ns not in (None, b)
                               for s, b in zip(sups, before)), what='the nominal')


@pytest.mark.parametrize('twist', [False, True], ids=['int32', 'twist'])
def test_fast_and_message_path_publish_the_same_cmds_and_events(ros, tmp_path, twist):
    model = maze_like_model(tmp_path / 'grid.npz')
    yaml = twist_params_file(tmp_path / 'twist.yaml') if twist else GRID_YAML
    fast = supervisor(ros, model, 'fast', 'auto', yaml)
    slow = supervisor(ros, model, 'slow', 'disabled', yaml)
    assert fast.fast_path == (True, True, True) and slow.fast_path == (False, False, False)
    robot = Robot(ros, ('fast', 'slow'), twist)
    ros.spin_until(lambda: fast.active and slow.active, what='autostart')
    ros.spin_until(lambda: robot.state_pub.get_subscription_count() == 2
                   and robot.nominal_pub.get_subscription_count() == 2
                   and all(len(robot.cmds[s]) > 0 for s in robot.cmds), what='discovery')
    sides = ('fast', 'slow')
    start = {s: len(robot.cmds[s]) for s in sides}
    # Safe steps, a push out of Z followed through its nudges, bad states and actions.
    cell = (8, 8)
    script: list[tuple[int, tuple[float, ...]]] = [(2, cell)] * 3 + [(3, (3.0, 8.0))]
    expected = 0
    for nominal, state in script:
        robot.nominal(nominal)
        wait_for_nominal(ros, (fast, slow), [s.arbiter.nominal_ns for s in (fast, slow)])
        robot.state_pub.publish(Float64MultiArray(data=[float(v) for v in state]))
        expected += 1
        settle(ros, robot, sides, start['fast'] + expected)
    cell = (3, 8)
    for _ in range(12):  # follow the fast side's nudges (the other side must agree)
        last = robot.value(robot.cmds['fast'][-1])
        if twist:
            action = next((a for a, t in TWISTS.items() if (last[0], last[5]) == t), -1)
        else:
            action = last
        dr, dc = GRID_MOVES.get(action, (0, 0))
        cell = (cell[0] + dr, cell[1] + dc)
        robot.state_pub.publish(Float64MultiArray(data=[float(cell[0]), float(cell[1])]))
        expected += 1
        settle(ros, robot, sides, start['fast'] + expected)
    bad_states = [(8.0, math.nan), (8.0, math.inf), (8.0, 8.0, 1.0), (), (1e308, 1e308)]
    for state in bad_states:
        robot.state_pub.publish(Float64MultiArray(data=list(state)))
        expected += 1
        settle(ros, robot, sides, start['fast'] + expected)
    robot.nominal(7)  # unknown index / twist beyond the limits: a rejection and a stop
    expected += 1
    settle(ros, robot, sides, start['fast'] + expected)

    def events(side):  # what the script caused (the stops before the first state came
        # while discovery went on, so each side has its own number of them)
        return [{k: v for k, v in e.items() if k not in ('seq', 'stamp')}
                for e in robot.events[side] if e['reason'] != 'no state received yet']
    ros.spin_until(lambda: len(events('fast')) == len(events('slow')), 10.0,
                   'the same number of events')
    fast_cmds = [robot.value(c) for c in robot.cmds['fast'][start['fast']:]]
    slow_cmds = [robot.value(c) for c in robot.cmds['slow'][start['slow']:]]
    assert fast_cmds == slow_cmds
    assert len(set(map(str, fast_cmds))) >= 3  # passthrough, nudges and stops
    fast_events = events('fast')
    assert fast_events == events('slow')
    # every bad state but the finite (1e308, 1e308), which is outside L (a stop), and the nominal
    assert sum(e['kind'] == 'rejected' for e in fast_events) == len(bad_states) - 1 + 1
    assert any(e['reason'] == 'illegitimate: L fails' for e in fast_events)
    assert fast.rejected == slow.rejected and fast.nudges == slow.nudges > 0
    assert fast.status() == slow.status()


def _hostile_states() -> list[bytes]:
    good = serialize_message(Float64MultiArray(data=[8.0, 8.0]))
    head = good[:16]  # header, 0 dims, offset 0, the data length; then padding, the data
    return [
        good[:-1], good[:9], good[:3], b'',  # truncated
        head[:12] + struct.pack('<I', 3) + good[16:],  # 3 values announced, 2 there
        head[:12] + struct.pack('<I', 1) + good[16:],  # 1 announced, 2 there: extra bytes
        good[:4] + struct.pack('<I', 2 ** 32 - 1) + good[8:],  # huge dims
        head[:12] + struct.pack('<I', 2 ** 31) + good[16:],  # huge data length
        good[:20] + struct.pack('<2d', 8.0, math.nan),  # NaN
        b'\x00\x07' + good[2:],  # not CDR
    ]


def test_raw_hostile_bytes_are_rejections_with_a_stop(ros, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    sup = supervisor(ros, model, 'fast', 'auto')
    robot = Robot(ros, ('fast',), twist=False)
    ros.spin_until(lambda: sup.active and robot.state_pub.get_subscription_count() == 1
                   and len(robot.cmds['fast']) > 0, what='discovery')
    robot.nominal(2)
    ros.spin_until(lambda: sup.arbiter.nominal_ns is not None, what='the nominal')
    hostile = _hostile_states()
    # (longer than 8 bytes cannot be sent: DDS refuses a payload beyond a bounded type's size)
    nominals = [b'', b'\x00\x01\x00\x00\x02', serialize_message(Int32(data=9)),
                b'\x00\x07\x00\x00\x02\x00\x00\x00']
    for buf in hostile:
        n = len(robot.cmds['fast'])
        robot.state_pub.publish(buf)
        settle(ros, robot, ('fast',), n + 1)
        assert robot.cmds['fast'][-1].data == -1
    for buf in nominals:
        n = len(robot.cmds['fast'])
        robot.nominal_pub.publish(buf)
        settle(ros, robot, ('fast',), n + 1)
        assert robot.cmds['fast'][-1].data == -1
    ros.spin_until(lambda: sum(e['kind'] == 'rejected' for e in robot.events['fast'])
                   == len(hostile) + len(nominals), what='every rejection')
    reasons = [e['reason'] for e in robot.events['fast'] if e['kind'] == 'rejected']
    assert all(r.startswith(('state rejected', 'nominal rejected')) for r in reasons), reasons
    assert any('NaN or infinite' in r for r in reasons)
    assert any('truncated' in r for r in reasons) and any('dimensions in' in r for r in reasons)
    assert sup.errors == 0
    robot.nominal(2)  # a good pair restores passthrough
    ros.spin_until(lambda: sup.arbiter.nominal_ns is not None, what='the nominal')
    n = len(robot.cmds['fast'])
    robot.state_pub.publish(Float64MultiArray(data=[8.0, 8.0]))
    settle(ros, robot, ('fast',), n + 1)
    assert robot.cmds['fast'][-1].data == 2
