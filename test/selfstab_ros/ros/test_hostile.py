"""Nothing on the graph kills the supervisor: kill paths, stamps, huge twists, a fuzz run.

Each test starts the node as its own process (``python -m selfstab_ros.ros.supervisor_node``) and
talks to it over DDS like any other participant; after every hostile request the node must
still answer and still publish commands, and exit 0 on Ctrl-C without a traceback.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import Twist
from lifecycle_msgs.srv import ChangeState
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32, String
from std_srvs.srv import SetBool, Trigger

from selfstab_ros.testing import (
    LockStep,
    maze_like_model,
    stop_process,
    twist_command_overrides,
    wait_until_active,
)

ROOT = Path(__file__).resolve().parents[3]
GRID_YAML = ROOT / 'config' / 'supervisor_grid.yaml'
NS = '/hostile'
TIMEOUT = 30.0


class Peer:
    """A participant on the graph: publishers, a cmd and events subscription, service calls."""

    def __init__(self, cmd_type=Int32, state_type=Float64MultiArray, nominal_type=Int32):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.node = Node('hostile_peer', namespace=NS, context=self.context)
        self.executor.add_node(self.node)
        self.state = self.node.create_publisher(state_type, 'state', 10)
        self.nominal = self.node.create_publisher(nominal_type, 'nominal_cmd', 10)
        self.cmds: list = []
        self.events: list[dict] = []
        self.node.create_subscription(cmd_type, 'cmd', self.cmds.append, 1000)
        self.node.create_subscription(String, 'supervisor_events',
                                      lambda m: self.events.append(json.loads(m.data)), 1000)

    def spin_until(self, predicate, timeout=TIMEOUT, what='condition'):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, srv_type, name: str, request, timeout=TIMEOUT):
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(lambda: client.service_is_ready(), timeout, f'service {name}')
            future = client.call_async(request)
            self.spin_until(future.done, timeout, f'answer of {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def still_publishing(self, n: int = 3) -> None:
        start = len(self.cmds)
        self.spin_until(lambda: len(self.cmds) >= start + n, what='cmd still published')

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)


def start(node_processes, tmp_path: Path, *params: str):
    model = maze_like_model(tmp_path / 'grid.npz')
    args = ['--params-file', str(GRID_YAML), '-p', f'model_path:={model}',
            '-p', 'rate_hz:=20.0', '-r', f'__ns:={NS}']
    for p in params:
        args += ['-p', p]
    return node_processes.start('selfstab_ros.ros.supervisor_node', args, 'sup')


def finish(proc) -> str:
    code = stop_process(proc)
    log = proc.log.read_text()
    assert code == 0, log
    assert 'Traceback' not in log, log
    return log


@pytest.fixture
def peer():
    p = Peer()
    try:
        yield p
    finally:
        p.close()


def _param(name: str, type_: int, **value) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(type=type_, **value))


def test_no_service_parameter_or_lifecycle_request_kills_the_node(peer, node_processes,
                                                               tmp_path):
    proc = start(node_processes, tmp_path)
    try:
        peer.spin_until(lambda: -1 in [c.data for c in peer.cmds], what='first stop')
        for path in ('/', '.'):
            req = SetParameters.Request(parameters=[_param(
                'save_path', ParameterType.PARAMETER_STRING, string_value=path)])
            assert peer.call(SetParameters, f'{NS}/supervisor/set_parameters',
                             req).results[0].successful
            answer = peer.call(Trigger, f'{NS}/supervisor/save_model', Trigger.Request())
            assert not answer.success and path in answer.message, answer
            peer.still_publishing()
        # ParameterValue.type = 99: refused with a reason; a good one beside it still applies
        bad = _param('rate_hz', 99, double_value=5.0)
        good = _param('state_timeout', ParameterType.PARAMETER_DOUBLE, double_value=0.4)
        res = peer.call(SetParameters, f'{NS}/supervisor/set_parameters',
                        SetParameters.Request(parameters=[bad, good])).results
        assert [r.successful for r in res] == [False, True] and res[0].reason, res
        res = peer.call(SetParametersAtomically,
                        f'{NS}/supervisor/set_parameters_atomically',
                        SetParametersAtomically.Request(parameters=[good, bad])).result
        assert not res.successful and res.reason, res
        peer.still_publishing()
        # lifecycle transitions that are not valid now: 3 (activate) while active, 99
        for tid in (3, 99):
            req = ChangeState.Request()
            req.transition.id = tid
            answer = peer.call(ChangeState, f'{NS}/supervisor/change_state', req)
            assert answer.success is False
            peer.still_publishing()
        req = ChangeState.Request()
        req.transition.label = 'no_such_transition'
        assert peer.call(ChangeState, f'{NS}/supervisor/change_state', req).success is False
        # still supervising: a safe pair passes the nominal through
        ok = peer.call(SetBool, f'{NS}/supervisor/enable', SetBool.Request(data=True))
        assert ok.success

        def passes() -> bool:
            n = len(peer.cmds)
            peer.nominal.publish(Int32(data=2))
            peer.state.publish(Float64MultiArray(data=[8.0, 8.0]))
            peer.spin_for(0.2)
            return 2 in [c.data for c in peer.cmds[n:]]
        peer.spin_until(passes, what='passthrough after the hostile requests')
        assert proc.poll() is None
    finally:
        log = finish(proc)
    assert 'internal error' not in log or 'answered' in log


def test_stamps_and_twists_of_an_odometry_robot(node_processes, tmp_path):
    peer = Peer(cmd_type=Twist, state_type=Odometry, nominal_type=Twist)
    twists = twist_command_overrides()
    proc = start(node_processes, tmp_path, 'state_type:=odometry',
                 'state_fields:=[pose.pose.position.x, pose.pose.position.y]',
                 'state_cell_size:=[0.5]', 'nominal_type:=twist', 'cmd_type:=twist',
                 'trigger:=state', *twists)
    try:
        clock = peer.node.get_clock()

        def odom(x, y, stamp_ns=None):
            m = Odometry()
            m.header.frame_id = 'odom'
            t = clock.now().nanoseconds if stamp_ns is None else stamp_ns
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(t), 1_000_000_000)
            m.pose.pose.position.x, m.pose.pose.position.y = x, y
            m.pose.pose.orientation.w = 1.0
            return m

        def twist(vx, wz=0.0):
            t = Twist()
            t.linear.x, t.angular.z = vx, wz
            return t

        def send(nominal, state):
            n = len(peer.cmds)
            peer.nominal.publish(nominal)
            peer.spin_for(0.05)
            peer.state.publish(state)
            peer.spin_until(lambda: len(peer.cmds) > n, what='a cmd')
            peer.spin_for(0.05)
            return [(c.linear.x, c.angular.z) for c in peer.cmds[n:]]

        def rejected(words):
            return any(words in e['reason'] for e in peer.events if e['kind'] == 'rejected')

        peer.spin_until(lambda: peer.state.get_subscription_count() > 0, what='discovery')
        peer.spin_until(lambda: (0.3, 0.0) in send(twist(0.3), odom(4.0, 4.0)),
                        what='passthrough of an idle-free twist')
        # 1e308 never passes: rejected (beyond max_linear), stop
        out = send(twist(1e308), odom(4.0, 4.0))
        assert all(math.isfinite(a) and math.isfinite(b) for a, b in out)
        peer.spin_until(lambda: rejected('max_linear'), what='1e308 rejection')
        assert (1e308, 0.0) not in [(c.linear.x, c.angular.z) for c in peer.cmds]
        # a NaN state stamped 100 s ahead does not advance the stamp; the next state is taken
        nan = odom(math.nan, 4.0, clock.now().nanoseconds + 100 * 10**9)
        send(twist(0.3), nan)
        peer.spin_until(lambda: rejected('NaN'), what='NaN rejection')
        assert (0.3, 0.0) in send(twist(0.3), odom(4.0, 4.0))
        # a valid state stamped sec = 2**31 - 1: rejected, and later states still pass
        send(twist(0.3), odom(4.0, 4.0, (2**31 - 1) * 10**9))
        peer.spin_until(lambda: rejected('ahead of the node clock'), what='future rejection')
        assert (0.3, 0.0) in send(twist(0.3), odom(4.0, 4.0))
        # the sender's clock jumps back a minute (bag loop): re-anchored with a warning
        assert (0.3, 0.0) in send(twist(0.3), odom(4.0, 4.0, clock.now().nanoseconds
                                                    - 60 * 10**9))
        peer.spin_until(lambda: any(e['kind'] == 'clock_jump' for e in peer.events),
                        what='clock jump event')
        # and a slightly older stamp than the last one is out of order
        send(twist(0.3), odom(4.0, 4.0, clock.now().nanoseconds - 61 * 10**9))
        peer.spin_until(lambda: rejected('out of order'), what='order rejection')
    finally:
        peer.close()
        log = finish(proc)
    assert 'jumped back' in log


def test_fuzz_ten_thousand_mixed_messages_and_requests(peer, node_processes, tmp_path):
    """About 10^4 random states, nominals and requests: 0 crashes, only configured commands."""
    proc = start(node_processes, tmp_path, 'trigger:=timer', 'rate_hz:=50.0')
    rng = np.random.default_rng(10)
    specials = [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, 8.0, 2**53, 5e-324]
    sent = 0
    try:
        peer.spin_until(lambda: len(peer.cmds) > 0, what='first cmd')
        param_client = peer.node.create_client(SetParameters, f'{NS}/supervisor/set_parameters')
        life_client = peer.node.create_client(ChangeState, f'{NS}/supervisor/change_state')
        save_client = peer.node.create_client(Trigger, f'{NS}/supervisor/save_model')
        peer.spin_until(lambda: param_client.service_is_ready() and life_client.service_is_ready()
                        and save_client.service_is_ready(), what='services')
        answered = resent = 0

        def ask(client, request):
            # One request at a time: a burst beyond the service queue depth is dropped by DDS.
            # Right after discovery a response can be lost in transport (the service matched
            # the client's request writer before its response reader): resend, up to 3 times;
            # a node that stopped answering fails all of them.
            nonlocal answered, resent
            for attempt in range(3):
                future = client.call_async(request)
                try:
                    peer.spin_until(future.done, timeout=5, what=f'answer {answered}')
                except AssertionError:
                    if attempt == 2:
                        raise
                    client.remove_pending_request(future)
                    resent += 1
                    continue
                answered += 1
                return

        for client in (param_client, life_client, save_client):  # warm up every response path
            ask(client, SetParameters.Request() if client is param_client
                else ChangeState.Request() if client is life_client else Trigger.Request())

        names = ['rate_hz', 'state_timeout', 'strategy', 'nudge_period', 'learning', 'enabled',
                 'save_path', 'no_such', 'trigger', 'between_nudges']
        for i in range(10_000):
            r = rng.random()
            if r < 0.55:
                n = int(rng.choice([2, 2, 2, 0, 1, 3, 50]))
                data = [float(rng.choice(specials)) if rng.random() < 0.3
                        else float(rng.integers(-3, 25)) for _ in range(n)]
                peer.state.publish(Float64MultiArray(data=data))
            elif r < 0.97:
                v = int(rng.choice([0, 1, 2, 3, -1, 4, 2**31 - 1, -2**31]))
                peer.nominal.publish(Int32(data=v))
            elif r < 0.985:
                t = int(rng.choice([1, 2, 3, 4, 9, 99, 0, -1 % 256]))
                p = ParameterMsg(name=str(rng.choice(names)),
                                 value=ParameterValue(type=t, double_value=float(
                                     rng.choice(specials)), integer_value=int(
                                     rng.integers(-5, 5)), string_value='/'))
                ask(param_client, SetParameters.Request(parameters=[p]))
            elif r < 0.995:
                req = ChangeState.Request()
                req.transition.id = int(rng.choice([0, 1, 2, 3, 4, 99, 255]))
                ask(life_client, req)
            else:
                ask(save_client, Trigger.Request())
            sent += 1
            if i % 10 == 0:
                peer.spin_for(0.005)  # a pace the node can follow, so it decides on most
        # put it back in a known state and check it still supervises
        for tid in (1, 3):  # configure, activate (each refused unless valid now)
            req = ChangeState.Request()
            req.transition.id = tid
            peer.call(ChangeState, f'{NS}/supervisor/change_state', req)
        peer.still_publishing(10)
        assert proc.poll() is None
    finally:
        log = finish(proc)
    values = {c.data for c in peer.cmds}
    assert values <= {-1, 0, 1, 2, 3}, values
    assert len(values) > 2  # it did supervise between the hostile inputs
    assert 'internal error' not in log, log
    assert resent <= 3, f'{resent} requests needed a resend'
    print(f'fuzz: {sent} messages and requests, {answered} requests all answered '
          f'({resent} resent after a lost response), '
          f'{len(peer.cmds)} cmds, values {sorted(values)}, '
          f'{sum(e["kind"] == "rejected" for e in peer.events)} rejections, '
          f'{log.count("internal error")} internal errors logged')


def test_the_spin_loop_survives_a_callback_exception_and_keeps_the_stop_going(tmp_path):
    from rclpy.parameter import Parameter

    from selfstab_ros.ros.executors import spin
    from selfstab_ros.ros.supervisor_node import SupervisorNode
    from selfstab_ros.testing import RosHarness

    model = maze_like_model(tmp_path / 'grid.npz')
    ros = RosHarness()
    try:
        sup = ros.add(SupervisorNode(context=ros.context, parameter_overrides=[
            Parameter('model_path', value=str(model))]))
        stops = []
        listener = ros.add(Node('listener', context=ros.context))
        listener.create_subscription(Int32, 'cmd', lambda m: stops.append(m.data), 100)
        raised = []

        def broken() -> None:
            raised.append(1)
            if len(raised) >= 5:
                rclpy.shutdown(context=ros.context)
                return
            raise RuntimeError('a bug in some callback')
        sup.create_timer(0.05, broken)
        spin(ros.executor, ros.context, sup)  # returns when the context shuts down
        assert len(raised) == 5 and sup.errors == 4
        assert -1 in stops
    finally:
        ros.close()


def test_learning_in_a_node_process_records_only_action_steps(peer, node_processes,
                                                             tmp_path):
    """Learning from an empty model in a node process: steps answered with the stop command
    (-1, no action's) or across a rejected input are not learned; the saved model says so."""
    from selfstab_ros.core import SafetyModel
    start_model = maze_like_model(tmp_path / 'empty.npz', learned=False)
    saved = tmp_path / 'learned.npz'
    proc = start(node_processes, tmp_path, f'model_path:={start_model}', f'save_path:={saved}',
                 'trigger:=paired', 'learning:=true', 'state_timeout:=5.0',
                 'nominal_timeout:=5.0', 'diagnostics_period:=0.1')
    try:
        peer.spin_until(lambda: peer.state.get_subscription_count() > 0
                        and peer.nominal.get_subscription_count() > 0
                        and peer.node.count_publishers(f'{NS}/cmd') > 0, what='discovery')
        wait_until_active(peer.node, peer.executor, f'{NS}/supervisor', TIMEOUT)
        lock = LockStep(peer.executor, peer.state, peer.nominal, peer.cmds,
                        value=lambda m: m.data, timeout=TIMEOUT)

        def saved_transitions() -> int:
            answer = peer.call(Trigger, f'{NS}/supervisor/save_model', Trigger.Request())
            assert answer.success, answer.message
            return int(SafetyModel.load(saved).omega.transitions.sum())

        def send(nominal: int, cell) -> int:
            return lock.send(Float64MultiArray(data=[float(v) for v in cell]),
                             Int32(data=nominal))

        # One pair, state then nominal (the lock-step order), answered by the nominal; the
        # first fresh state completes no step, so nothing is learned yet: the baseline, read
        # from the saved model itself (the diagnostics' counter was seen one ahead of Omega).
        lock.sync(Float64MultiArray(data=[8.0, 8.0]), Int32(data=2), 2)
        baseline = saved_transitions()
        assert baseline == 0
        answers = [send(2, cell) for cell in [(8, 9), (8, 10), (0, 10), (8, 10), (8, 11)]]
        assert answers == [2, 2, -1, 2, 2]  # (0, 10) is outside L: stop
        # A state that cannot be read, answered by the policy as every state is: the
        # rejection's stop command answers the pair, and the watchdog repeats it on each tick
        # until a good state comes, so stops may come before the next pair's answer.
        assert send(2, (math.nan, 1.0)) == -1
        watchdog = lock.sync(Float64MultiArray(data=[8.0, 12.0]), Int32(data=2), 2)
        assert set(watchdog) <= {-1}, watchdog
        answers += [2, send(2, (8, 13))]
        assert answers[-1] == 2
        saved_transitions()
    finally:
        finish(proc)
    model = SafetyModel.load(saved)
    # learned: (8,8)->(8,9), (8,9)->(8,10), (8,10)->(0,10) (E, then pushed), (8,10)->(8,11),
    # (8,12)->(8,13); not: the step after the stop at (0,10), the one across the NaN
    learned = int(model.omega.transitions.sum())
    assert learned == int(model.omega.transitions[2]) == baseline + 5, (
        answers, baseline, model.omega.transitions)


def _hostile_bytes(rng: np.random.Generator, good: bytes) -> bytes:
    """A serialized state, mangled: truncated, a length or dims field changed, NaN, noise."""
    kind = int(rng.integers(6))
    buf = bytearray(good)
    if kind == 0:
        return bytes(buf[:int(rng.integers(0, len(buf)))])
    if kind == 1:  # the data length (bytes 12..16) or the dims count (4..8) says anything
        at = 12 if rng.random() < 0.5 else 4
        buf[at:at + 4] = int(rng.choice([0, 1, 3, 50, 2**31, 2**32 - 1])).to_bytes(4, 'little')
        return bytes(buf)
    if kind == 2:  # a NaN, inf or huge value in the data
        at = 20 + 8 * int(rng.integers(2))
        buf[at:at + 8] = np.float64(rng.choice([math.nan, math.inf, 1e308])).tobytes()
        return bytes(buf)
    if kind == 3:  # flipped bytes anywhere
        for _ in range(int(rng.integers(1, 4))):
            buf[int(rng.integers(len(buf)))] = int(rng.integers(256))
        return bytes(buf)
    if kind == 4:
        return bytes(buf) + rng.bytes(int(rng.integers(1, 64)))
    return rng.bytes(int(rng.integers(0, 80)))


def test_fuzz_raw_bytes_on_the_fast_path(peer, node_processes, tmp_path):
    """About 3000 mangled serialized states and nominals on the fast path: 0 crashes."""
    from rclpy.serialization import serialize_message
    proc = start(node_processes, tmp_path, 'trigger:=state', 'fast_path:=auto')
    rng = np.random.default_rng(15)
    try:
        peer.spin_until(lambda: len(peer.cmds) > 0, what='first cmd')
        good_state = serialize_message(Float64MultiArray(data=[8.0, 8.0]))
        raw = 0
        for i in range(3000):
            r = rng.random()
            if r < 0.6:
                peer.state.publish(_hostile_bytes(rng, good_state))
                raw += 1
            elif r < 0.75:  # an Int32 is at most 8 bytes: DDS refuses to send longer ones
                peer.nominal.publish(rng.bytes(int(rng.integers(0, 9))))
                raw += 1
            elif r < 0.9:
                peer.nominal.publish(Int32(data=int(rng.integers(-1, 5))))
            else:
                peer.state.publish(Float64MultiArray(data=[8.0, float(rng.integers(5, 17))]))
            if i % 10 == 0:
                peer.spin_for(0.005)
        peer.nominal.publish(Int32(data=2))
        peer.spin_for(0.1)
        n = len(peer.cmds)
        peer.spin_until(lambda: (peer.state.publish(Float64MultiArray(data=[8.0, 8.0]))
                                 or peer.spin_for(0.05) or 2 in {c.data for c in peer.cmds[n:]}),
                        what='passthrough after the fuzz')
        assert proc.poll() is None
    finally:
        log = finish(proc)
    values = {c.data for c in peer.cmds}
    assert values <= {-1, 0, 1, 2, 3}, values
    assert 'internal error' not in log, log
    # (the events topic keeps the last 10 and the inputs' queues 10: not every one arrives)
    reasons = [e['reason'] for e in peer.events if e['kind'] == 'rejected']
    rejected = len(reasons)
    for why in ('truncated', 'NaN or infinite', 'encapsulation kind', 'after the last field',
                'nominal action index unreadable'):
        assert any(why in r for r in reasons), (why, reasons[:20])
    print(f'raw fuzz: {raw} mangled messages, {len(peer.cmds)} cmds, {rejected} rejections')
