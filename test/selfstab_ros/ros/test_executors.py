"""run_node, the one main of every node: exit 0 on Ctrl-C, 2 and one line on a bad setup."""
from __future__ import annotations

import pytest
import rclpy
from rclpy.node import Node

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.ros.executors import make_executor, run_node, spin

ARGS = ['test_node', '--ros-args']


class _Probe(Node):
    """A real node that records its destruction."""

    destroyed = False

    def destroy_node(self) -> None:
        self.destroyed = True
        super().destroy_node()


class _Made:
    """A make_node that builds a real node and remembers it."""

    def __init__(self, fail: Exception | None = None) -> None:
        self.fail = fail
        self.node: _Probe | None = None

    def __call__(self) -> Node:
        if self.fail is not None:
            raise self.fail
        self.node = _Probe('run_node_test')
        return self.node


def test_ctrl_c_in_spin_ends_quietly_and_shuts_rclpy_down():
    made, spun = _Made(), []

    def interrupted(node: Node) -> None:
        spun.append(node.get_name())
        raise KeyboardInterrupt

    run_node('test_node', made, ARGS, interrupted)  # returns: the process exits 0
    assert spun == ['run_node_test']
    assert made.node is not None and made.node.destroyed
    assert not rclpy.ok()


class _PublishesThroughShutdown(Node):
    """A node whose timer is mid-callback when the context goes down, then publishes.

    What a SIGINT does to a node whose timer publishes: rclpy's signal thread shuts the
    context down while the main thread runs the callback, whose publish then raises RCLError.
    """

    def __init__(self) -> None:
        super().__init__('publishes_through_shutdown')
        from std_msgs.msg import Int32
        self.msg = Int32()
        self.pub = self.create_publisher(Int32, 'through_shutdown', 10)
        self.ticks = 0
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self.ticks += 1
        self.pub.publish(self.msg)
        if self.ticks == 3:
            self.context.try_shutdown()
            self.pub.publish(self.msg)  # RCLError: publisher's context is invalid


@pytest.mark.parametrize('kind', [None, 'single_threaded', 'events'])
def test_a_callback_that_the_shutdown_interrupts_ends_quietly(kind):
    made: list[_PublishesThroughShutdown] = []

    def make() -> Node:
        made.append(_PublishesThroughShutdown())
        return made[-1]

    def on_executor(node: Node) -> None:
        executor = make_executor(kind, node.context)
        executor.add_node(node)
        spin(executor, node.context, node)

    run_node('test_node', make, ARGS, None if kind is None else on_executor)  # no exception
    assert made and made[0].ticks == 3 and not rclpy.ok()


def test_a_start_up_that_the_shutdown_interrupts_ends_quietly():
    # A Ctrl-C while the node is being built: rclpy's signal thread shuts the context down and
    # the construction's next rcl call raises RCLError (seen with the recorder).
    def make() -> Node:
        node = _Probe('started_through_shutdown')
        rclpy.get_default_context().try_shutdown()
        from std_msgs.msg import Int32
        node.create_publisher(Int32, 'too_late', 10)  # RCLError: the context is invalid
        return node

    run_node('test_node', make, ARGS)  # no exception
    assert not rclpy.ok()


def test_a_start_up_error_while_the_context_is_up_still_escapes():
    with pytest.raises(RuntimeError, match='a real bug'):
        run_node('test_node', _Made(RuntimeError('a real bug')), ARGS)
    assert not rclpy.ok()


def test_an_exception_while_the_context_is_up_still_escapes():
    def broken(node: Node) -> None:
        raise RuntimeError('a real bug')

    with pytest.raises(RuntimeError, match='a real bug'):
        run_node('test_node', _Made(), ARGS, broken)
    assert not rclpy.ok()


def test_a_configuration_error_exits_2_with_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        run_node('test_node', _Made(ConfigError('params.yaml: rate_hz must be > 0, got -1')),
                 ARGS)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == 'test_node: params.yaml: rate_hz must be > 0, got -1\n'
    assert not rclpy.ok()


def test_a_bad_params_file_exits_2_before_rclpy_starts(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    actions: [E, W, N, S]\n', encoding='utf-8')
    with pytest.raises(SystemExit) as exc:
        run_node('supervisor', _Made(), ['supervisor', '--ros-args', '--params-file', str(bad)])
    assert exc.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'supervisor: {bad}: actions[2]'), lines


def test_an_error_while_spinning_exits_2_and_destroys_the_node(capsys):
    made = _Made()

    def broken_spin(node: Node) -> None:
        raise ConfigError('bad executor')

    with pytest.raises(SystemExit) as exc:
        run_node('test_node', made, ARGS, broken_spin)
    assert exc.value.code == 2 and capsys.readouterr().err == 'test_node: bad executor\n'
    assert made.node is not None and made.node.destroyed and not rclpy.ok()


def _spin_to_shutdown(executor, context, node) -> None:
    """Spin until a callback shuts the context down: spin returns or, as rclpy.spin does when
    the shutdown comes inside a call (the EventsExecutor's), raises ExternalShutdownException."""
    from rclpy.executors import ExternalShutdownException
    try:
        spin(executor, context, node)
    except ExternalShutdownException:
        pass
    assert not context.ok()


@pytest.mark.parametrize('kind', ['single_threaded', 'events'])
def test_spin_runs_timers_and_messages_until_the_context_shuts_down(kind):
    import time

    from rclpy.context import Context
    from std_msgs.msg import Int32
    context = Context()
    rclpy.init(context=context, args=[])
    node = Node('spin_test', context=context)
    fired: list[float] = []
    heard: list[int] = []
    pub = node.create_publisher(Int32, 'spin_test_topic', 10)
    node.create_subscription(Int32, 'spin_test_topic', lambda m: heard.append(m.data), 10)

    def tick() -> None:
        fired.append(time.monotonic())
        pub.publish(Int32(data=len(fired)))
        if len(fired) == 30:
            context.try_shutdown()
    node.create_timer(0.01, tick)
    executor = make_executor(kind, context)
    executor.add_node(node)
    start = time.monotonic()
    _spin_to_shutdown(executor, context, node)
    took = time.monotonic() - start
    assert len(fired) == 30
    assert heard == list(range(1, len(heard) + 1)) and len(heard) >= 25, heard
    assert took < 5.0, took  # it returned at the shutdown, not at a later timeout
    node.destroy_node()


class _Faulty(Node):
    """A node whose timer raises now and then: spin reports it and publishes the stop command."""

    def __init__(self, context) -> None:
        super().__init__('faulty', context=context)
        self.ticks = self.reported = self.stops = 0
        self.errors: list[str] = []
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self.ticks += 1
        if self.ticks >= 40:
            self.context.try_shutdown()
        elif self.ticks % 5 == 0:
            raise RuntimeError(f'tick {self.ticks}')

    def report_error(self, where: str, exc: BaseException) -> None:
        self.reported += 1
        self.errors.append(f'{where}: {exc}')

    def publish_stop(self) -> None:
        self.stops += 1


@pytest.mark.parametrize('kind', ['single_threaded', 'events'])
def test_an_exception_out_of_a_callback_is_answered_and_spinning_goes_on(kind):
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, args=[])
    node = _Faulty(context)
    executor = make_executor(kind, context)
    executor.add_node(node)
    _spin_to_shutdown(executor, context, node)
    assert node.ticks == 40  # the timer kept firing after each of the seven exceptions
    assert node.errors == [f'spin: tick {k}' for k in range(5, 40, 5)]
    assert node.stops == node.reported == 7
    node.destroy_node()
