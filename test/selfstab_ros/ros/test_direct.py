"""ros/direct.py: the hot calls skip rclpy's Python wrappers, and messages flow exactly as before.

Over real DDS, under both executors the supervisor offers: a subscription made direct still
hands every message (raw bytes or a message) to its callback once, in order; the raw publisher
is rclpy's C++ call with the pinned rclpy (so a silent fallback is caught) and its bytes arrive;
a destroyed publisher raises instead of crashing. The supervisor's own state and nominal
subscriptions and its cmd publisher take the shortcuts.
"""
from __future__ import annotations

import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.subscription import Subscription
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.ros.direct import direct_dispatch, raw_publisher
from selfstab_ros.ros.executors import make_executor
from selfstab_ros.ros.supervisor_node import SupervisorNode
from selfstab_ros.testing import maze_like_model

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor, predicate, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, 'timed out'
        executor.spin_once(timeout_sec=0.05)


@pytest.mark.parametrize('kind', ['events', 'single_threaded'])
def test_direct_subscriptions_and_raw_publisher_deliver_every_message_once(context, kind):
    node = Node('direct_probe', context=context)
    executor = make_executor(kind, context=context)
    try:
        raw_got: list[bytes] = []
        msg_got: list[int] = []
        either_got: list[tuple[int, bool]] = []

        def either(msg, info=None):  # a callback taking the message info or not
            either_got.append((msg.data, info is None))

        raw_sub = node.create_subscription(Int32, 'direct', raw_got.append, 100, raw=True)
        msg_sub = node.create_subscription(Int32, 'direct', lambda m: msg_got.append(m.data),
                                           100)
        either_sub = node.create_subscription(Int32, 'direct', either, 100)
        assert direct_dispatch(raw_sub) and direct_dispatch(msg_sub)
        assert direct_dispatch(either_sub)
        assert direct_dispatch(raw_sub)  # again: it is already direct
        # a one-argument callback keeps the real enum (Python executors compare it by
        # identity); one that takes the info too gets the plain value
        assert msg_sub._callback_type is Subscription.CallbackType.MessageOnly
        assert either_sub._callback_type is not Subscription.CallbackType.MessageOnly
        assert either_sub._callback_type.value == Subscription.CallbackType.MessageOnly.value
        assert type(raw_sub) is not Subscription and isinstance(raw_sub, Subscription)
        # the executor's per-message reads are plain attributes now
        assert 'handle' in vars(raw_sub) and 'callback' in vars(raw_sub)
        assert raw_sub.handle is raw_sub._Subscription__subscription
        assert raw_sub.CallbackType.MessageOnly.value == \
            Subscription.CallbackType.MessageOnly.value
        assert raw_sub._callback_type is Subscription.CallbackType.MessageOnly

        pub = node.create_publisher(Int32, 'direct', 100)
        publish = raw_publisher(pub)
        assert publish == pub.handle.publish_raw  # the C++ call, not the Python wrapper
        executor.add_node(node)
        spin_until(executor, lambda: pub.get_subscription_count() == 3)
        sent = [serialize_message(Int32(data=i)) for i in range(20)]
        for buf in sent:
            publish(buf)
        spin_until(executor, lambda: len(raw_got) >= 20 and len(msg_got) >= 20
                   and len(either_got) >= 20)
        executor.spin_once(timeout_sec=0.2)  # nothing more comes
        assert raw_got == sent
        assert msg_got == list(range(20))
        # the EventsExecutor reads the plain value and passes the message alone; rclpy's
        # Python executor sees no MessageOnly member and passes the info too
        assert either_got == [(i, kind == 'events') for i in range(20)]
    finally:
        executor.shutdown()
        node.destroy_node()


def test_raw_publish_on_a_destroyed_publisher_raises(context):
    node = Node('direct_destroyed', context=context)
    pub = node.create_publisher(Int32, 'gone', 10)
    publish = raw_publisher(pub)
    publish(serialize_message(Int32(data=1)))
    node.destroy_publisher(pub)
    with pytest.raises(Exception, match='publisher pointer is invalid'):
        publish(serialize_message(Int32(data=2)))
    node.destroy_node()


def test_a_callback_taking_message_info_is_left_as_it_is(context):
    # (never spun: this rclpy's EventsExecutor fails on such callbacks, direct or not)
    node = Node('direct_info', context=context)
    info_sub = node.create_subscription(Int32, 'direct', lambda m, info: None, 10)
    assert not direct_dispatch(info_sub)
    assert type(info_sub) is Subscription
    node.destroy_node()


def test_other_publishers_and_subscriptions_are_left_as_they_are():
    class Elsewhere:
        """A publisher of another shape (another rclpy, a wrapper): its own publish is used."""

        def __init__(self) -> None:
            self.sent: list[bytes] = []

        def publish(self, msg: bytes) -> None:
            self.sent.append(msg)

    other = Elsewhere()
    raw_publisher(other)(b'\x00\x01\x00\x00')
    assert other.sent == [b'\x00\x01\x00\x00']
    assert not direct_dispatch(object())


def test_the_supervisors_hot_topics_take_the_shortcuts(context, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    args = ['--ros-args', '--params-file', str(ROOT / 'config' / 'supervisor_grid.yaml')]
    for fast_path in ('auto', 'disabled'):
        node = SupervisorNode(namespace=f'/direct_{fast_path}', context=context, cli_args=args,
                              parameter_overrides=[Parameter('model_path', value=str(model)),
                                                   Parameter('fast_path', value=fast_path)])
        try:
            topics = {s.topic_name: s for s in node.subscriptions}
            for name in ('state', 'nominal_cmd'):
                sub = topics[f'/direct_{fast_path}/{name}']
                assert type(sub) is not Subscription, name
                assert sub.raw == (fast_path == 'auto')
                assert sub._callback_type is not Subscription.CallbackType.MessageOnly
            assert node._publish_bytes == node._cmd_pub.handle.publish_raw
        finally:
            node.destroy_node()


@pytest.mark.parametrize('kind', ['events', 'single_threaded'])
def test_a_supervisor_answers_over_dds_with_the_shortcuts(context, tmp_path, kind):
    """One safe state after a nominal: the cmd is the nominal, through both shortcuts."""
    model = maze_like_model(tmp_path / 'grid.npz')
    args = ['--ros-args', '--params-file', str(ROOT / 'config' / 'supervisor_grid.yaml')]
    executor = make_executor(kind, context=context)
    sup = SupervisorNode(namespace='/direct_dds', context=context, cli_args=args,
                         parameter_overrides=[Parameter('model_path', value=str(model)),
                                              Parameter('trigger', value='state')])
    robot = Node('direct_robot', namespace='/direct_dds', context=context)
    try:
        cmds: list[int] = []
        robot.create_subscription(Int32, 'cmd', lambda m: cmds.append(m.data), 100)
        state = robot.create_publisher(Float64MultiArray, 'state', 100)
        nominal = robot.create_publisher(Int32, 'nominal_cmd', 100)
        executor.add_node(sup)
        executor.add_node(robot)
        spin_until(executor, lambda: sup.active and state.get_subscription_count() == 1
                   and nominal.get_subscription_count() == 1
                   and robot.count_publishers('/direct_dds/cmd') == 1)
        nominal.publish(Int32(data=2))
        spin_until(executor, lambda: sup.arbiter.nominal_ns is not None)
        for _ in range(5):  # the first is decided by the whole rule, the rest repeated
            state.publish(Float64MultiArray(data=[8.0, 8.0]))
        spin_until(executor, lambda: cmds.count(2) >= 5)
        executor.spin_once(timeout_sec=0.2)  # nothing more comes
        # until it takes its first state the watchdog sends the stop (-1), also after the
        # states went out; then one cmd per state
        first = cmds.index(2)
        assert set(cmds[:first]) <= {-1} and cmds[first:] == [2] * 5, cmds
    finally:
        executor.shutdown()
        robot.destroy_node()
        sup.destroy_node()
