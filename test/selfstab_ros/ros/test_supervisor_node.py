"""The supervisor node in one process: real rclpy, a private Context, real DDS on loopback."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import SetBool, Trigger

from selfstab_ros.core import MANHATTAN, Box, SafetyModel
from selfstab_ros.ros.supervisor_node import SupervisorNode
from selfstab_ros.testing import GRID_MOVES, RosHarness, maze_like_model, twist_params_file

ROOT = Path(__file__).resolve().parents[3]
GRID_YAML = ROOT / 'config' / 'supervisor_grid.yaml'
LANDER_YAML = ROOT / 'config' / 'supervisor_lander.yaml'
MOVES = GRID_MOVES  # N S E W; N decreases the row
STOP = -1
TIMEOUT = 20.0


def step(cell: tuple[int, int], action: int) -> tuple[int, int]:
    """Move the simulated point robot; the stop command (-1) keeps it in place."""
    dr, dc = MOVES.get(action, (0, 0))
    return cell[0] + dr, cell[1] + dc


class Harness:
    """The robot side: publishes state and nominal, records cmd, events and diagnostics."""

    def __init__(self, ros: Ros, namespace: str = '', *, state_type=Float64MultiArray,
                 nominal_type=Int32, cmd_type=Int32, state_topic: str = 'state') -> None:
        self.node = Node('harness', namespace=namespace, context=ros.context)
        ros.add(self.node)
        self.state_pub = self.node.create_publisher(state_type, state_topic, 10)
        self.nominal_pub = self.node.create_publisher(nominal_type, 'nominal_cmd', 10)
        self.supervisor: SupervisorNode | None = None
        self.cmds: list = []
        self.events: list[dict] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self.node.create_subscription(cmd_type, 'cmd', self.cmds.append, 100)
        self.node.create_subscription(
            String, 'supervisor_events', lambda m: self.events.append(json.loads(m.data)), 100)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diagnostics.extend(s for s in msg.status if self.node.get_namespace() in s.name)

    def state(self, values) -> None:
        self.state_pub.publish(Float64MultiArray(data=[float(v) for v in values]))

    def nominal(self, action: int) -> None:
        self.nominal_pub.publish(Int32(data=action))

    def values(self) -> list:
        return [c.data for c in self.cmds]


class Ros(RosHarness):
    """A private context and executor; nodes added here are destroyed at teardown."""

    timeout = TIMEOUT

    def supervisor(self, params: dict, *, namespace: str = '', yaml: Path | None = GRID_YAML,
                   extra_args: tuple[str, ...] = ()) -> SupervisorNode:
        args = ['--ros-args']
        if yaml is not None:
            args += ['--params-file', str(yaml)]
        args += list(extra_args)
        # Generous timeouts: a loaded test machine must not make inputs stale by accident.
        params = {'state_timeout': 5.0, 'nominal_timeout': 5.0, **params}
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = SupervisorNode(namespace=namespace, context=self.context, cli_args=args,
                              parameter_overrides=overrides)
        return self.add(node)

    def connect(self, sup: SupervisorNode, h: Harness) -> None:
        """Wait until discovery matched every topic between harness and supervisor."""
        h.supervisor = sup
        self.spin_until(lambda: h.state_pub.get_subscription_count() > 0
                        and h.nominal_pub.get_subscription_count() > 0
                        and sup.count_subscribers('cmd') > 0
                        and sup.count_subscribers('supervisor_events') > 0, what='discovery')

    def prime(self, h: Harness, nominal: int = 2, state=(8, 8)) -> None:
        """Send a safe pair until its passthrough arrives; from then on inputs are fresh, so
        the watchdog is silent and every cmd answers the pair just sent."""
        self.spin_until(lambda: self._resend(h, nominal, state), what='first passthrough')

    def _resend(self, h: Harness, nominal: int, state) -> bool:
        n = len(h.cmds)
        self.nominal(h, nominal)
        h.state(state)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if len(h.cmds) > n and h.cmds[-1].data == nominal:
                return True
        return False

    def send(self, h: Harness, nominal: int, state) -> object:
        """Publish a nominal and a state, return the next cmd value."""
        n = len(h.cmds)
        self.nominal(h, nominal)
        h.state(state)
        self.spin_until(lambda: len(h.cmds) > n, what='a cmd')
        return h.cmds[n].data

    def expect(self, h: Harness, nominal: int, state, expected) -> None:
        """Publish a nominal and a state, and wait for the cmd ``expected`` (watchdog stops
        published meanwhile, e.g. while an earlier input was bad, are skipped)."""
        n = len(h.cmds)
        self.nominal(h, nominal)
        h.state(state)
        self.spin_until(lambda: expected in h.values()[n:], what=f'cmd {expected}')

    def _resend_twist(self, h: Harness, nominal: int, state, linear_x: float) -> bool:
        n = len(h.cmds)
        self.nominal(h, nominal)
        h.state(state)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if any(c.twist.linear.x == linear_x for c in h.cmds[n:]):
                return True
        return False

    def nominal(self, h: Harness, nominal: int) -> None:
        """Publish a nominal and wait until the supervisor holds it (the state trigger pairs
        a state with the latest nominal, and two topics do not keep a common order)."""
        sup = h.supervisor
        before = sup.arbiter.nominal_ns if sup is not None else None
        h.nominal(nominal)
        if sup is not None and sup.params.trigger == 'state':
            self.spin_until(lambda: sup.arbiter.nominal_ns != before, what='the nominal')


@pytest.fixture
def ros():
    r = Ros()
    try:
        yield r
    finally:
        r.close()


@pytest.fixture
def model_path(tmp_path):
    return str(maze_like_model(tmp_path / 'grid.npz'))


def test_grid_yaml_loads_and_passes_nominal_through_while_safe(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'state',
                          'diagnostics_period': 0.1})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    assert sup.params.strategy == 'field' and sup.params.actions == ('N', 'S', 'E', 'W')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 2, (8, 8)) == 2
    assert ros.send(h, 0, (8, 9)) == 0
    assert ros.send(h, 3, (15, 15)) == 3
    ros.spin_until(lambda: any(d.level == DiagnosticStatus.OK for d in h.diagnostics),
                   what='OK diagnostics')
    ok = next(d for d in h.diagnostics if d.level == DiagnosticStatus.OK)
    keys = {kv.key for kv in ok.values}
    assert {'d_Z', 'target', 'sigma', 'P(sigma|a)', 'confidence', 'nudges', 'recoveries ended',
            'last recovery time', 'rejected inputs'} <= keys


def test_nudges_lead_the_point_robot_back_to_safety(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired', 'strategy': 'greedy',
                          'exit_hysteresis': 2, 'diagnostics_period': 0.1})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    cell = (2, 3)  # d_Z = 4 + 3 = 7 to the safe square (6,6)-(15,15)
    cmds = []
    for _ in range(30):
        cmds.append(ros.send(h, 0, cell))  # the policy keeps saying N, away from safety
        if cmds[-1] == 0:
            break
        cell = step(cell, cmds[-1])
    # Recovery time equals the extent of perturbation (paper, Fig. 1b): 7 nudges, S then E
    # (greedy ties go to the lower class), then the nominal: inside Z nothing is overridden,
    # the exit hysteresis (2) only delays the 'ended' event to the second safe state.
    assert cmds == [1, 1, 1, 1, 2, 2, 2, 0] and cell == (6, 6)
    assert ros.send(h, 0, cell) == 0
    ros.spin_until(lambda: any(e['kind'] == 'ended' for e in h.events), what='ended event')
    started = next(e for e in h.events if e['kind'] == 'started')
    ended = next(e for e in h.events if e['kind'] == 'ended')
    assert started['extent'] == 7.0 and ended['steps'] == 7 and ended['nudges'] == 7
    assert [e['seq'] for e in h.events] == list(range(len(h.events)))
    assert sup.nudges == 7 and sup.recoveries['ended'] == 1


def test_recovering_diagnostics_warn_with_sigma_and_probability(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired',
                          'diagnostics_period': 0.05})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    cmd = ros.send(h, 0, (3, 8))
    assert cmd == 1  # S: towards the safe square
    ros.spin_until(lambda: any(d.level == DiagnosticStatus.WARN for d in h.diagnostics),
                   what='WARN diagnostics')
    warn = {kv.key: kv.value for kv in
            next(d for d in h.diagnostics if d.level == DiagnosticStatus.WARN).values}
    assert warn['mode'] == 'nudge' and warn['sigma'] == '(1,0)'
    assert float(warn['P(sigma|a)']) == 1.0 and float(warn['d_Z']) == 3.0
    assert json.loads(warn['target']) == [6.0, 8.0]


def test_stop_on_illegitimate_state(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'state'})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 2, (0, 5)) == STOP
    ros.spin_until(lambda: any(e['kind'] == 'stop' and 'illegitimate' in e['reason']
                               for e in h.events), what='stop event')
    assert sup.status()[0] == DiagnosticStatus.ERROR
    assert ros.send(h, 2, (8, 8)) == 2


def test_timer_trigger_passthrough_then_stop_on_stale_state(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'timer', 'rate_hz': 50.0,
                          'state_timeout': 0.3, 'nominal_timeout': 5.0,
                          'diagnostics_period': 0.1})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    # Before any input the timer already publishes the stop command.
    ros.spin_until(lambda: STOP in h.values(), what='stop before input')
    ros.prime(h)
    n = len(h.cmds)
    # Silence: the state goes stale and the timer keeps the robot stopped.
    ros.spin_until(lambda: h.values()[-3:] == [STOP] * 3 and len(h.cmds) > n + 10,
                   what='stop on stale state')
    ros.spin_until(lambda: any(e['kind'] == 'stop' and 'stale state' in e['reason']
                               for e in h.events), what='stale event')
    ros.spin_until(lambda: any(d.level == DiagnosticStatus.ERROR and 'stale state' in d.message
                               for d in h.diagnostics), what='ERROR diagnostics')


def test_watchdog_of_paired_trigger_publishes_stop_on_silence(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired', 'rate_hz': 50.0,
                          'state_timeout': 1.0})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 1, (9, 9)) == 1
    n = len(h.cmds)
    ros.spin_until(lambda: h.values()[n:].count(STOP) >= 3, what='watchdog stops')


@pytest.mark.parametrize('bad, reason', [
    ((8.0, math.nan), 'NaN'), ((8.0, math.inf), 'NaN or infinite'), ((8.0, 8.0, 1.0), '3 values'),
    ((), '0 values')])
def test_malformed_state_gives_stop_and_a_rejection(ros, model_path, bad, reason):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'state'})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 2, (8, 8)) == 2
    assert ros.send(h, 2, bad) == STOP
    ros.spin_until(lambda: any(e['kind'] == 'rejected' for e in h.events), what='rejection')
    rejected = next(e for e in h.events if e['kind'] == 'rejected')
    assert reason in rejected['reason'] and rejected['reason'].startswith('state rejected')
    assert sup.rejected == 1 and sup.status()[0] == DiagnosticStatus.ERROR
    ros.expect(h, 2, (8, 8), 2)  # the next good state restores passthrough
    assert sup.status()[0] == DiagnosticStatus.OK


def test_unknown_action_index_gives_stop(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired'})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 3, (8, 8)) == 3
    n = len(h.cmds)
    h.nominal(7)
    ros.spin_until(lambda: len(h.cmds) > n, what='stop')
    assert h.cmds[n].data == STOP
    ros.spin_until(lambda: any('unknown action index 7' in e['reason'] for e in h.events),
                   what='rejection event')
    ros.expect(h, 3, (8, 8), 3)


def _pose(x: float, y: float, frame: str, sec: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec = sec
    msg.pose.position.x, msg.pose.position.y = x, y
    msg.pose.orientation.w = 1.0
    return msg


def test_stamped_state_wrong_frame_and_out_of_order_and_twist_nominal(ros, model_path):
    """PoseStamped state quantized to cells, TwistStamped nominal matched to the nearest action."""
    twist_params = {f'commands.{name}.linear.x': vx for name, vx in
                    (('N', 1.0), ('S', -1.0), ('E', 0.0), ('W', 0.0))}
    twist_params.update({'commands.E.angular.z': -1.0, 'commands.W.angular.z': 1.0})
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired',
                          'state_type': 'pose_stamped', 'state_frame_id': 'map',
                          'state_fields': ['pose.position.x', 'pose.position.y'],
                          'state_cell_size': [0.5], 'state_origin': [0.0],
                          'nominal_type': 'twist_stamped', 'cmd_type': 'twist',
                          'stamp_jump': 5.0, **twist_params}, yaml=None)
    h = Harness(ros, state_type=PoseStamped, nominal_type=TwistStamped, cmd_type=Twist)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)

    def send(pose: PoseStamped, vx: float, wz: float = 0.0, expected=(0.0, 0.0)):
        """Publish a pair; wait for the expected cmd (watchdog stops may come between)."""
        nominal = TwistStamped()
        nominal.header.frame_id = 'base_link'
        nominal.twist.linear.x, nominal.twist.angular.z = vx, wz
        n = len(h.cmds)
        h.nominal_pub.publish(nominal)
        h.state_pub.publish(pose)
        ros.spin_until(lambda: expected in [(c.linear.x, c.angular.z) for c in h.cmds[n:]],
                       what=f'cmd {expected}')
        assert all(math.isfinite(v) for c in h.cmds for v in (c.linear.x, c.linear.y,
                                                               c.linear.z, c.angular.x,
                                                               c.angular.y, c.angular.z))
        return expected

    # (4.0, 4.1) m -> cell (8, 8): safe; the nominal twist itself goes through.
    send(_pose(4.0, 4.1, 'map', 10), 0.3, 0.1, expected=(0.3, 0.1))
    # The wrong frame: stop (zero twist) and a rejection naming the frame.
    send(_pose(4.0, 4.0, 'odom', 11), 0.3)
    ros.spin_until(lambda: any("frame_id 'odom'" in e['reason'] for e in h.events
                               if e['kind'] == 'rejected'), what='frame rejection')
    # Out of order: older than the last accepted stamp (10 s).
    send(_pose(4.0, 4.0, 'map', 9), 0.3)
    ros.spin_until(lambda: any('out of order' in e['reason'] for e in h.events
                               if e['kind'] == 'rejected'), what='order rejection')
    # Unsafe cell (1.5 m -> row 3): the nudge is action S, published as its twist.
    send(_pose(1.5, 4.0, 'map', 12), 1.0, expected=(-1.0, 0.0))
    # NaN in the nominal twist: stop, never a non-finite command.
    send(_pose(4.0, 4.0, 'map', 13), math.nan)
    ros.spin_until(lambda: any('NaN' in e['reason'] for e in h.events
                               if e['kind'] == 'rejected'), what='NaN rejection')
    assert sup.rejected == 3


def test_learning_builds_omega_and_psi_and_saves_a_model_that_loads(ros, tmp_path):
    empty = maze_like_model(tmp_path / 'empty.npz', learned=False)
    saved = tmp_path / 'learned.npz'
    sup = ros.supervisor({'model_path': str(empty), 'save_path': str(saved),
                          'trigger': 'paired', 'learning': False})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    enable = h.node.create_client(SetBool, 'supervisor/enable')
    learn = h.node.create_client(SetBool, 'supervisor/learn')
    save = h.node.create_client(Trigger, 'supervisor/save_model')

    def call(client, request):
        ros.spin_until(client.service_is_ready, what='service')
        future = client.call_async(request)
        ros.spin_until(future.done, what='service reply')
        return future.result()

    assert call(learn, SetBool.Request(data=True)).success
    assert call(enable, SetBool.Request(data=True)).success
    rng = np.random.default_rng(0)
    cell = (8, 8)
    for _ in range(40):
        action = int(rng.integers(0, 4))
        cmd = ros.send(h, action, cell)
        assert cmd == action  # safe: passthrough (the empty model still knows L and Z)
        nxt = step(cell, cmd)
        cell = nxt if 6 <= nxt[0] <= 15 and 6 <= nxt[1] <= 15 else cell
    ros.send(h, 0, cell)  # the last transition is observed when its next state arrives
    assert sup.learned == 40
    reply = call(save, Trigger.Request())
    assert reply.success, reply.message
    model = SafetyModel.load(saved)
    assert int(model.omega.transitions.sum()) == 40
    assert len(model.visited) > 5
    probs = model.omega.probabilities()
    # N moves the row by -1 (class 1 of unit_moves) whenever it was not blocked at the edge.
    assert probs[0, 1] > 0 or model.omega.transitions[0] == 0
    assert call(learn, SetBool.Request(data=False)).success and not sup.params.learning


def test_two_namespaced_supervisors_side_by_side_one_remapped(ros, tmp_path):
    path = str(maze_like_model(tmp_path / 'grid.npz'))
    sup1 = ros.supervisor({'model_path': path, 'trigger': 'state'}, namespace='robot1')
    sup2 = ros.supervisor({'model_path': path, 'trigger': 'state'}, namespace='robot2',
                          extra_args=('-r', 'state:=pose_cells'))
    h1 = Harness(ros, 'robot1')
    h2 = Harness(ros, 'robot2', state_topic='pose_cells')
    ros.spin_until(lambda: sup1.active and sup2.active, what='autostart')
    ros.connect(sup1, h1)
    ros.connect(sup2, h2)
    ros.prime(h1)
    ros.prime(h2)
    assert ros.send(h1, 2, (8, 8)) == 2
    assert ros.send(h2, 0, (3, 8)) == 1  # robot2 is unsafe: nudged S
    assert ros.send(h1, 3, (8, 8)) == 3
    assert 1 not in h1.values() and set(h2.values()) <= {1, 2, STOP}
    assert sup1.nudges == 0 and sup2.nudges == 1


def test_parameters_out_of_range_or_read_only_are_rejected(ros, model_path):
    sup = ros.supervisor({'model_path': model_path})
    ros.spin_until(lambda: sup.active, what='autostart')
    for name, value in [('nudge_period', 0), ('exit_hysteresis', 5000), ('rate_hz', 1e6),
                        ('state_timeout', -1.0), ('strategy', 'bogus'),
                        ('between_nudges', 'dance'), ('trigger', 'state'),
                        ('cmd_type', 'twist'), ('nudge_period', 'two')]:
        result = sup.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, (name, value)
        assert result.reason
    assert sup.params.nudge_period == 1 and sup.params.trigger == 'timer'
    assert sup.set_parameters([Parameter('rate_hz', value=40.0)])[0].successful
    # the watchdog timer runs at the new rate (rclpy's public list of the node's timers)
    assert 25_000_000 in {t.timer_period_ns for t in sup.timers}
    assert sup.set_parameters([Parameter('nudge_period', value=3)])[0].successful
    assert sup.stabilizer.config.nudge_period == 3


def test_out_of_range_override_at_start_raises_a_clear_error(ros, model_path):
    from rclpy.exceptions import InvalidParameterValueException

    from selfstab_ros.core.errors import ConfigError
    with pytest.raises(InvalidParameterValueException, match='nudge_period'):
        ros.supervisor({'model_path': model_path, 'nudge_period': 0})
    with pytest.raises(ConfigError, match='strategy'):
        ros.supervisor({'model_path': model_path, 'strategy': 'bogus'})


@pytest.mark.parametrize('content, words', [
    (None, 'does not exist'), (b'not a zip file at all', 'corrupt'),
    (b'PK\x03\x04truncated', 'corrupt')])
def test_missing_or_corrupt_model_refuses_to_activate_and_keeps_stopping(
        ros, tmp_path, content, words):
    path = tmp_path / 'model.npz'
    if content is not None:
        path.write_bytes(content)
    sup = ros.supervisor({'model_path': str(path), 'trigger': 'state', 'rate_hz': 50.0,
                          'diagnostics_period': 0.1})
    h = Harness(ros)
    ros.spin_until(lambda: words in sup.status()[1], what='autostart refused')
    assert not sup.active
    ros.spin_until(lambda: h.values().count(STOP) >= 5, what='stop commands')
    h.nominal(2)
    h.state((8, 8))
    ros.spin_until(lambda: any(d.level == DiagnosticStatus.ERROR and words in d.message
                               for d in h.diagnostics), what='ERROR diagnostics')
    assert set(h.values()) == {STOP}


def test_a_configuration_that_does_not_fit_the_model_refuses_to_activate(ros, model_path):
    sup = ros.supervisor({'model_path': model_path}, yaml=LANDER_YAML)
    ros.spin_until(lambda: 'differ' in sup.status()[1], what='autostart refused')
    assert not sup.active


def test_disabled_passes_nominal_through_even_when_unsafe(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'state', 'enabled': False})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 0, (3, 8)) == 0
    assert sup.status()[0] == DiagnosticStatus.WARN
    assert sup.set_parameters([Parameter('enabled', value=True)])[0].successful
    assert ros.send(h, 0, (3, 8)) == 1


def test_lander_yaml_box_override_and_lookahead(ros, tmp_path):
    from selfstab_ros.core import SignStateChanges
    names = ('x', 'y', 'vx', 'vy', 'angle', 'angular_velocity', 'leg1', 'leg2')
    inf = math.inf
    model = SafetyModel.empty(('noop', 'left', 'main', 'right'),
                              Box((-1.5,) + (-inf,) * 7, (1.5,) + (inf,) * 7),
                              Box((-1.5,) + (-inf,) * 7, (1.5,) + (inf,) * 7), MANHATTAN,
                              SignStateChanges.for_attributes(names, 1e-4), state_names=names)
    zero = np.zeros(8)
    for a, dx in ((0, 0.0), (1, -0.05), (2, 0.0), (3, 0.05)):
        for _ in range(5):
            model.observe(zero, a, zero + np.eye(8)[0] * dx + np.eye(8)[3] * 0.01)
    path = model.save(tmp_path / 'lander.npz')
    # the file's box, actions and commands with greedy (its shield needs recorded flights)
    sup = ros.supervisor({'model_path': str(path), 'trigger': 'state', 'strategy': 'greedy',
                          'nudge_period': 10, 'exit_hysteresis': 3}, yaml=LANDER_YAML)
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    assert sup.params.strategy == 'greedy' and sup.params.nudge_period == 10
    ros.connect(sup, h)
    ros.prime(h, 2, [0.1, 1.0, 0, 0, 0, 0, 0, 0])
    assert ros.send(h, 2, [0.1, 1.0, 0, 0, 0, 0, 0, 0]) == 2  # |x| <= 0.4: the nominal
    unsafe = [0.6, 1.0, 0, 0, 0, 0, 0, 0]
    assert ros.send(h, 2, unsafe) == 1  # recovery step 0, a nudge: left moves x towards 0
    for _ in range(9):
        assert ros.send(h, 2, unsafe) == 2  # steps 1..9, between nudges (nu = 10): nominal
    assert ros.send(h, 2, unsafe) == 1  # step 10: the next nudge


def test_nudge_period_with_hold_commands_in_between(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired', 'nudge_period': 2,
                          'exit_hysteresis': 1, 'strategy': 'greedy'})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    cell, cmds = (3, 8), []
    for _ in range(10):
        cmds.append(ros.send(h, 3, cell))
        if cmds[-1] == 3:
            break
        cell = step(cell, cmds[-1])
    # nu = 2: nudge, hold, nudge, hold, nudge; then Z holds (k = 1) and W (3) passes through.
    assert cmds == [1, STOP, 1, STOP, 1, 3] and cell == (6, 8)


def test_stop_on_stale_nominal_while_states_keep_coming(ros, model_path):
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'state', 'rate_hz': 20.0,
                          'nominal_timeout': 0.4})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)

    def states_only() -> bool:
        h.state((8, 8))
        ros.executor.spin_once(timeout_sec=0.05)
        return any(e['kind'] == 'stop' and 'stale nominal' in e['reason'] for e in h.events)

    ros.spin_until(states_only, what='stale nominal stop')
    n = len(h.cmds)
    ros.spin_until(lambda: h.values()[n:].count(STOP) >= 2, what='stop commands')
    assert 'stale nominal' in sup.status()[1]
    ros.expect(h, 1, (8, 8), 1)  # a fresh nominal hands control back


def test_lifecycle_without_autostart_and_reconfigure_after_fixing_the_model(ros, tmp_path):
    path = tmp_path / 'later.npz'
    sup = ros.supervisor({'model_path': str(path), 'trigger': 'state', 'autostart': False,
                          'rate_hz': 50.0})
    h = Harness(ros)
    ros.connect(sup, h)
    ros.spin_until(lambda: h.values().count(STOP) >= 3, what='stop while unconfigured')
    assert sup.trigger_configure() != TransitionCallbackReturn.SUCCESS  # no file yet
    assert 'does not exist' in sup.status()[1]
    maze_like_model(path)
    assert sup.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert sup.status() == (DiagnosticStatus.ERROR, 'inactive: configured, not supervising')
    n = len(h.cmds)
    h.nominal(2)
    h.state((8, 8))
    ros.spin_until(lambda: h.values()[n:].count(STOP) >= 3, what='stop while inactive')
    assert 2 not in h.values()
    assert sup.trigger_activate() == TransitionCallbackReturn.SUCCESS
    ros.prime(h)
    assert sup.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    n = len(h.cmds)
    ros.spin_until(lambda: h.values()[n:].count(STOP) >= 3, what='stop after deactivate')


def test_twist_commands_from_a_nested_params_file(ros, tmp_path, model_path):
    yaml = twist_params_file(tmp_path / 'twist.yaml', hold=False, trigger='state',
                             nominal_type='int32', cmd_type='twist_stamped',
                             cmd_frame_id='base_link')
    sup = ros.supervisor({'model_path': model_path}, yaml=yaml)
    h = Harness(ros, cmd_type=TwistStamped)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.spin_until(lambda: ros._resend_twist(h, 0, (8, 8), 0.5), what='N as a twist')
    n = len(h.cmds)
    ros.nominal(h, 3)
    h.state((3, 8))  # unsafe: nudge S
    ros.spin_until(lambda: any(c.twist.linear.x == -0.5 for c in h.cmds[n:]), what='S twist')
    assert all(c.header.frame_id == 'base_link' for c in h.cmds)
    assert sup.params.cmd_type == 'twist_stamped'


def test_diagnostics_tell_the_truth_after_a_silence(ros, model_path):
    """Mid-recovery, the input goes silent: diagnostics say stop, not nudge and an old d_Z."""
    sup = ros.supervisor({'model_path': model_path, 'trigger': 'paired', 'state_timeout': 0.3,
                          'nominal_timeout': 0.3, 'diagnostics_period': 0.1})
    h = Harness(ros)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)
    ros.prime(h)
    assert ros.send(h, 2, (3, 8)) == 1  # a nudge S: recovering

    def latest() -> dict:
        return {kv.key: kv.value for kv in h.diagnostics[-1].values} if h.diagnostics else {}
    ros.spin_until(lambda: latest().get('output') == 'nudge', what='diagnostics of the nudge')
    assert latest()['mode'] == 'nudge' and float(latest()['d_Z']) == 3.0
    ros.spin_until(lambda: latest().get('output') == 'stop', what='diagnostics after silence')
    d = latest()
    assert d['mode'] == 'stop' and d['d_Z'] == '' and 'stale' in d['stop reason'], d
    assert h.diagnostics[-1].level == DiagnosticStatus.ERROR


def test_learning_records_only_steps_whose_command_was_an_action(ros, tmp_path):
    """Twist robot: an idle nominal twist (no action's) passes through and is never learned."""
    path = str(maze_like_model(tmp_path / 'empty.npz', learned=False))
    twists = {'N': 0.5, 'S': -0.5, 'E': 0.25, 'W': -0.25}
    sup = ros.supervisor({'model_path': path, 'trigger': 'paired', 'learning': True,
                          'nominal_type': 'twist', 'cmd_type': 'twist',
                          **{f'commands.{k}.linear.x': v for k, v in twists.items()}},
                         yaml=None)
    h = Harness(ros, nominal_type=Twist, cmd_type=Twist)
    ros.spin_until(lambda: sup.active, what='autostart')
    ros.connect(sup, h)

    sent = [0]

    def send(vx: float, cell) -> float:
        n = len(h.cmds)
        h.nominal_pub.publish(Twist(linear=_vec(vx)))
        h.state(cell)
        sent[0] += 1
        ros.spin_until(lambda: len(h.cmds) > n, what='a cmd')
        return h.cmds[-1].linear.x

    ros.spin_until(lambda: send(0.25, (8, 8)) == 0.25, what='first passthrough')
    # every priming pair (all E, safe) answered by its passthrough: none is still in flight
    # (the stops before the first state are not answers)
    ros.spin_until(lambda: sum(c.linear.x == 0.25 for c in h.cmds) >= sent[0],
                   what='the answers to the priming pairs')
    base = sup.learned
    plan = [0.25, 0.0, 0.25, 0.1, 0.25, 0.25]  # E, idle, E, not an action, E, E
    cell = [8, 9]
    for vx in plan:
        assert send(vx, tuple(cell)) == vx  # all passed through (safe)
        if vx == 0.25:
            cell[1] += 1
    send(0.25, tuple(cell))
    # a transition is learned at a step whose previous command was an action: after the
    # priming E and after each of the plan's 4 E, never after the idle twist or the 0.1
    assert sup.learned - base == 5, sup.learned - base
    assert int(sup.model.omega.transitions[2]) == sup.learned
    assert int(sup.model.omega.transitions[[0, 1, 3]].sum()) == 0


def _vec(x: float):
    from geometry_msgs.msg import Vector3
    return Vector3(x=float(x))


