"""The what-if over logs of other writers equals the bare arbiter fed the same messages by hand.

Two robots with no supervisor in their logs: a holonomic base (``nav_msgs/Odometry`` on
``/robot/odom``, ``geometry_msgs/Twist`` on ``/robot/cmd_vel_nominal``, 50 Hz, driving
axis-aligned at 0.5 m/s, 963 of its 3000 states outside Z, |x|, |y| <= 2) and a grid robot
(``Float64MultiArray`` state, ``Int32`` nominal), each written by mcap_ros2's writer, by
rosbags' rosbag2 writer (a bag folder) and recorded by this package's recorder from real DDS.
Under every trigger, the commands the what-if publishes are the commands of an arbiter built
from the same params file and fed the decoded messages by hand: ``on_state(t, vector)``,
``on_nominal(t, action, payload=...)`` in arrival order, and, for the timer, a tick every
1/rate_hz from the first message.
"""
from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.spec import load_spec
from selfstab_ros.offline.from_logs import LearnConfig, learn_logs
from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if
from selfstab_ros.recording.bag import open_log
from selfstab_ros.supervisor import prepare
from selfstab_ros.testing.synthetic import grid_model

TRIGGERS = ('timer', 'state', 'paired')
WRITERS = ('mcap_ros2', 'rosbags', 'recorder')
T0 = 1_700_000_000_000_000_000
HZ = 50
DT = 1_000_000_000 // HZ
NOMINAL_LAG = 2_000_000  # the policy answers each state 2 ms later
DIRS = {'E': (1, 0), 'W': (-1, 0), 'N': (0, 1), 'S': (0, -1)}

SPEC = """version: 1
name: holonomic_foreign
state: [x, y]
actions: ['E', 'W', 'N', 'S']
legitimate:
  box: {low: [-6.0, -6.0], high: [6.0, 6.0]}
safe:
  box: {low: [-2.0, -2.0], high: [2.0, 2.0]}
metric: {name: euclidean}
changes:
  sign:
    dead_band: 0.002
    step: 0.01
visited:
  deduplicate: false
"""
#: the onboarding example's params file shape
HOLONOMIC = {
    'rate_hz': 10.0, 'state_timeout': 0.5, 'nominal_timeout': 0.5, 'learning': False,
    'strategy': 'greedy', 'nudge_period': 1, 'exit_hysteresis': 1, 'max_nudges': 300,
    'between_nudges': 'hold', 'state_type': 'odometry',
    'state_fields': ['pose.pose.position.x', 'pose.pose.position.y'],
    'state_frame_id': 'odom', 'nominal_type': 'twist', 'cmd_type': 'twist',
    'twist_tolerance': 0.1,
    'commands': {'E': {'linear': {'x': 0.5}}, 'W': {'linear': {'x': -0.5}},
                 'N': {'linear': {'y': 0.5}}, 'S': {'linear': {'y': -0.5}},
                 'stop': {'linear': {'x': 0.0}}, 'hold': {'linear': {'x': 0.0}}}}
GRID = {'rate_hz': 10.0, 'state_timeout': 0.5, 'nominal_timeout': 0.5, 'strategy': 'greedy',
        'max_nudges': 200}


def holonomic_drive(n: int, extra: int) -> tuple[np.ndarray, list[str]]:
    """Legs out of Z and back along the axes, then back and forth inside it."""
    legs = [('E', 300), ('W', 300), ('N', 300), ('S', 300), ('W', 300), ('E', 300),
            ('S', 300), ('N', 300), ('E', extra), ('W', extra)]
    acts = [a for a, k in legs for _ in range(k)]
    acts += ['N', 'S'] * ((n - len(acts)) // 2)
    acts = (acts + ['E'] * n)[:n]
    pos = np.zeros((n, 2))
    for k in range(1, n):
        pos[k] = pos[k - 1] + 0.5 / HZ * np.array(DIRS[acts[k - 1]])
    return np.round(pos, 9), acts


def outside_z(pos: np.ndarray) -> int:
    return int(np.sum(np.any(np.abs(pos) > 2.0 + 1e-9, axis=1)))


def grid_drive(n: int) -> tuple[np.ndarray, list[int]]:
    """A walk inside the safe square, shoved 4 cells out of it every 60 steps (seeded)."""
    rng = np.random.default_rng(7)
    cell = np.array([10, 10])
    states, nominals = [], []
    moves = [(-1, 0), (1, 0), (0, 1), (0, -1)]  # N S E W
    for k in range(n):
        if k % 60 == 30:
            cell = np.clip(cell + 4 * np.array(moves[k // 60 % 4]), 1, 20)
        states.append(cell.copy())
        a = int(rng.integers(0, 4))
        nominals.append(a)
        if 6 <= cell[0] + moves[a][0] <= 15 and 6 <= cell[1] + moves[a][1] <= 15:
            cell = cell + np.array(moves[a])
        else:  # out-of-Z states walk back in, one cell a step
            cell = cell + np.sign(np.array([10, 10]) - cell)
    return np.array(states, dtype=float), nominals


class Robot:
    """One robot's messages (as plain values), its topics, types and params."""

    def __init__(self, kind: str, n: int) -> None:
        self.kind = kind
        if kind == 'holonomic':
            extra = next(e for e in range(200, 301)
                         if outside_z(holonomic_drive(3000, e)[0]) == 963)
            self.states, acts = holonomic_drive(n, extra)
            self.nominals = [(0.5 * DIRS[a][0], 0.5 * DIRS[a][1]) for a in acts]
            self.topics = ('/robot/odom', '/robot/cmd_vel_nominal')
            self.types = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/Twist')
        else:
            self.states, self.nominals = grid_drive(n)
            self.topics = ('/grid/state', '/grid/nominal_cmd')
            self.types = ('std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Int32')

    def state_dict(self, k: int, stamp: int) -> dict:
        if self.kind == 'grid':
            return {'layout': {'dim': [], 'data_offset': 0},
                    'data': [float(v) for v in self.states[k]]}
        x, y = self.states[k]
        return {'header': {'stamp': {'sec': stamp // 10**9, 'nanosec': stamp % 10**9},
                           'frame_id': 'odom'},
                'child_frame_id': 'base_link',
                'pose': {'pose': {'position': {'x': float(x), 'y': float(y), 'z': 0.0},
                                  'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
                         'covariance': [0.0] * 36},
                'twist': {'twist': {'linear': {'x': 0.0, 'y': 0.0, 'z': 0.0},
                                    'angular': {'x': 0.0, 'y': 0.0, 'z': 0.0}},
                          'covariance': [0.0] * 36}}

    def nominal_dict(self, k: int) -> dict:
        if self.kind == 'grid':
            return {'data': int(self.nominals[k])}
        vx, vy = self.nominals[k]
        return {'linear': {'x': vx, 'y': vy, 'z': 0.0}, 'angular': {'x': 0.0, 'y': 0.0, 'z': 0.0}}

    def params(self, folder: Path, trigger: str, model: Path) -> Path:
        values = {**(HOLONOMIC if self.kind == 'holonomic' else GRID), 'trigger': trigger,
                  'model_path': str(model)}
        path = folder / f'{self.kind}_{trigger}.yaml'
        path.write_text(yaml.safe_dump({'/**': {'ros__parameters': values}}))
        return path


def write_mcap_ros2(robot: Robot, path: Path) -> Path:
    from mcap_ros2.writer import Writer

    from selfstab_ros.recording.schemas import schema_text
    with open(path, 'wb') as fh:
        w = Writer(fh)
        schemas = [w.register_msgdef(t, schema_text(t)) for t in robot.types]
        for k in range(len(robot.states)):
            t = T0 + k * DT
            w.write_message(robot.topics[0], schemas[0], robot.state_dict(k, t), log_time=t,
                            publish_time=t, sequence=k)
            w.write_message(robot.topics[1], schemas[1], robot.nominal_dict(k),
                            log_time=t + NOMINAL_LAG, publish_time=t + NOMINAL_LAG, sequence=k)
        w.finish()
    return path


def write_rosbags(robot: Robot, path: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)

    def build(type_name: str, value):  # a nested dict as the typestore's message
        fields = {}
        for name, (node, payload) in store.fielddefs[type_name][1]:
            v = value[name]
            if int(node) == 2:  # a message
                fields[name] = build(payload, v)
            elif int(node) in (3, 4):  # an array or a sequence
                (inner_node, inner), _ = payload
                if int(inner_node) == 2:
                    fields[name] = [build(inner, x) for x in v]
                elif inner[0] == 'string':
                    fields[name] = list(v)
                else:
                    fields[name] = np.array(v, dtype=inner[0])
            else:
                fields[name] = v
        return store.types[type_name](**fields)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection(t, ty, typestore=store)
                 for t, ty in zip(robot.topics, robot.types)]
        for k in range(len(robot.states)):
            t = T0 + k * DT
            for conn, ty, value, at in ((conns[0], robot.types[0], robot.state_dict(k, t), t),
                                        (conns[1], robot.types[1], robot.nominal_dict(k),
                                         t + NOMINAL_LAG)):
                w.write(conn, at, store.serialize_cdr(build(ty, value), ty))
    return path


def fill(msg, value: dict):
    """Set a message's fields from a nested dict."""
    for name, v in value.items():
        if isinstance(v, dict):
            fill(getattr(msg, name), v)
        else:
            setattr(msg, name, v)
    return msg


def record_from_dds(robot: Robot, path: Path) -> Path:
    """Publish the robot's messages over real DDS, every 10 ms, with this package's recorder."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from selfstab_ros.ros.commands import message_class
    from selfstab_ros.ros.recorder import RecorderNode
    from selfstab_ros.testing import RosHarness

    ros = RosHarness()
    try:
        rec = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('status_period', value=0.0),
            Parameter('topics', value=list(robot.topics)),
            Parameter('types', value=[f'{t}={ty}' for t, ty in zip(robot.topics, robot.types)])
        ]))
        driver = ros.add(Node('driver', context=ros.context))
        classes = [message_class(ty) for ty in robot.types]
        pubs = [driver.create_publisher(c, t, 1000) for c, t in zip(classes, robot.topics)]
        ros.spin_until(lambda: all(p.get_subscription_count() for p in pubs), what='discovery')
        sent = [0]

        def tick() -> None:
            k = sent[0]
            if k >= len(robot.states):
                return
            for pub, cls, value in ((pubs[0], classes[0], robot.state_dict(k, time.time_ns())),
                                    (pubs[1], classes[1], robot.nominal_dict(k))):
                pub.publish(fill(cls(), value))
            sent[0] += 1
        driver.create_timer(0.01, tick)
        n = 2 * len(robot.states)
        ros.spin_until(lambda: rec.status().received >= n, timeout=120, what='the recording')
        summary = rec.close()
        assert summary.dropped == 0 and summary.written == n
    finally:
        ros.close()
    return path


def bare_commands(robot: Robot, log_path: Path, params: Path, model: Path,
                  by_publish_time: bool) -> list[tuple[int, str, object, str]]:
    """The hand feed: the decoded messages in arrival order, ticks at rate_hz."""
    sup = prepare.from_params_file(params, SafetyModel.load(model))
    arbiter = sup.new_arbiter()
    log = open_log(log_path)
    decode = {t: log.decoder(t) for t in robot.topics}
    messages = list(log.messages(list(robot.topics)))
    if by_publish_time:
        messages.sort(key=lambda m: m.publish_time)
    period = int(1e9 / sup.params.rate_hz)
    out, first, next_tick = [], None, None

    def took(t: int, command) -> None:
        if command is not None:
            out.append((t, command.kind.value, sup.command_value(command), command.reason))
    for m in messages:
        t = m.publish_time if by_publish_time else m.log_time
        if next_tick is None:
            next_tick = t + period
        while next_tick <= t:
            took(next_tick, arbiter.tick(next_tick))
            next_tick += period
        msg = decode[m.topic](m.data)
        if m.topic == robot.topics[0]:
            first = t if first is None else first
            took(t, arbiter.on_state(t, sup.state_adapter.convert(msg)))
        else:
            action, payload = sup.read_nominal(msg)
            took(t, arbiter.on_nominal(t, action, payload=payload))
    return [((t - first) / 1e9, *rest) for t, *rest in out]


@pytest.fixture(scope='module')
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp('foreign')
    out: dict = {}
    holonomic, grid = Robot('holonomic', 3000), Robot('grid', 600)
    (d / 'spec.yaml').write_text(SPEC)
    out['holonomic', 'mcap_ros2'] = write_mcap_ros2(holonomic, d / 'holonomic.mcap')
    out['holonomic', 'rosbags'] = write_rosbags(holonomic, d / 'holonomic_bag')
    out['grid', 'mcap_ros2'] = write_mcap_ros2(grid, d / 'grid.mcap')
    out['grid', 'rosbags'] = write_rosbags(grid, d / 'grid_bag')
    out['holonomic', 'recorder'] = record_from_dds(Robot('holonomic', 600), d / 'h_rec.mcap')
    out['grid', 'recorder'] = record_from_dds(grid, d / 'grid_rec.mcap')
    # the holonomic model, learned from the mcap_ros2 log with the paired params
    start = load_spec(d / 'spec.yaml').build_model()
    empty = start.save(d / 'empty.npz')
    learning = holonomic.params(d, 'paired', empty)
    model, report = learn_logs([out['holonomic', 'mcap_ros2']], learning, start,
                               LearnConfig(*holonomic.topics))
    assert report.learned > 2900
    out['holonomic', 'model'] = model.save(d / 'holonomic_model.npz')
    out['grid', 'model'] = grid_model(d / 'grid_model.npz')
    out['dir'] = d
    return out


@pytest.mark.parametrize('trigger', TRIGGERS)
@pytest.mark.parametrize('writer', WRITERS)
@pytest.mark.parametrize('kind', ['holonomic', 'grid'])
def test_what_if_commands_equal_the_bare_arbiters(logs, kind, writer, trigger):
    robot = Robot(kind, 3000 if kind == 'holonomic' and writer != 'recorder' else 600)
    model = logs[kind, 'model']
    params = robot.params(logs['dir'], trigger, model)
    path = logs[kind, writer]
    r = run_what_if(path, model, WhatIfConfig(state_topic=robot.topics[0],
                                              nominal_topic=robot.topics[1],
                                              params_file=str(params)))
    genuine = writer == 'recorder'
    assert r.order == ('publish-time' if genuine else 'log-time')
    bare = bare_commands(robot, path, params, model, by_publish_time=genuine)
    assert len(r.published) == len(bare) > 0
    assert r.published == bare
    assert r.steps == len(robot.states) and r.rejected_states == 0
    # every overridden step carries the arbiter's kind and reason
    assert all(r.kind[k] and r.reason[k] for k in np.flatnonzero(r.would_override))


@pytest.mark.parametrize('trigger', ['state', 'paired'])
@pytest.mark.parametrize('writer', ['mcap_ros2', 'rosbags'])
def test_the_foreign_holonomic_log_nudges_on_the_963_states_outside_z(logs, writer, trigger):
    robot = Robot('holonomic', 3000)
    model = logs['holonomic', 'model']
    params = robot.params(logs['dir'], trigger, model)
    r = run_what_if(logs['holonomic', writer], model, WhatIfConfig(
        state_topic='/robot/odom', nominal_topic='/robot/cmd_vel_nominal',
        params_file=str(params)))
    outside = np.any(np.abs(r.states) > 2.0 + 1e-9, axis=1)
    assert int(outside.sum()) == 963
    assert np.array_equal(r.would_override, outside)  # exactly the states outside Z
    assert [(x.kind, x.reason, x.steps) for x in r.reasons()] == [
        ('action', 'stabilizing nudge', 963)]
    kinds = Counter(r.kind)
    if trigger == 'state':  # the first state came before any nominal: a stop, no override
        assert kinds == {'nominal': 2036, 'action': 963, 'stop': 1}
        assert [(x.kind, x.reason) for x in r.other_answers()] == [
            ('stop', 'no nominal command received yet')]
    else:
        assert kinds == {'nominal': 2037, 'action': 963}
    text = r.to_text()
    assert 'overridden steps: 963 of 3000' in text
    assert 'action (stabilizing nudge): 963 steps, first at t=' in text


def test_stamps_on_another_clock_are_said_and_an_out_of_order_one_is_rejected(logs, tmp_path):
    """Log times of a sim clock from 100 s, wall-clock stamps: the node's clock is not in the
    log, so the stamps' distance to it is not replayed (said once), their order is; a stamp
    going back is rejected, counted and its reason listed."""
    from mcap_ros2.writer import Writer

    from selfstab_ros.recording.schemas import schema_text
    robot = Robot('holonomic', 3000)
    n, back = 300, 150
    path = tmp_path / 'sim_clock.mcap'
    with open(path, 'wb') as fh:
        w = Writer(fh)
        schemas = [w.register_msgdef(t, schema_text(t)) for t in robot.types]
        for k in range(n):
            t = 100_000_000_000 + k * DT  # sim time from 100 s
            stamp = T0 + (k - 2 if k == back else k) * DT  # the wall clock; one goes back
            w.write_message(robot.topics[0], schemas[0], robot.state_dict(k, stamp),
                            log_time=t, publish_time=t)
            w.write_message(robot.topics[1], schemas[1], robot.nominal_dict(k),
                            log_time=t + NOMINAL_LAG, publish_time=t + NOMINAL_LAG)
        w.finish()
    model = logs['holonomic', 'model']
    r = run_what_if(path, model, WhatIfConfig(
        state_topic='/robot/odom', nominal_topic='/robot/cmd_vel_nominal',
        params_file=str(robot.params(tmp_path, 'paired', model))))
    assert r.rejected_states == 1
    assert r.reason[back].startswith('state rejected: state out of order')
    assert sum(1 for w in r.warnings if 'on another clock than the log' in w) == 1
    # east at 0.01 m a step: x > 2 from state 201 on, nudged; the rejected one stopped
    assert Counter(r.kind) == {'nominal': 200, 'action': 99, 'stop': 1}
