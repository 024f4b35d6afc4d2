"""The bridge and policy nodes in one process: real rclpy over DDS on loopback, real physics."""
from __future__ import annotations

import time

import pytest
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger

from sim_bridge.bridge_node import SimBridgeNode
from sim_bridge.policy_node import PolicyNode

STAY = -1


class Stack(Node):
    """Plays the robot stack: answers every state with a fixed command."""

    def __init__(self, context, cmd: int = STAY, answer: bool = True) -> None:
        super().__init__('stack', context=context)
        self.cmd = cmd
        self.answer = answer
        self.pub = self.create_publisher(Int32, 'cmd', 10)
        self.states: list[list[float]] = []
        self.clock: list[float] = []
        self.create_subscription(Float64MultiArray, 'state', self._on_state, 100)
        self.create_subscription(Clock, '/clock', lambda m: self.clock.append(
            m.clock.sec + m.clock.nanosec * 1e-9), 100)

    def _on_state(self, msg) -> None:
        self.states.append(list(msg.data))
        if self.answer:
            self.pub.publish(Int32(data=self.cmd))


def bridge(graph, **params):
    return graph.ros.add(SimBridgeNode(context=graph.ros.context,
                                       parameter_overrides=graph.overrides(params)))


def call(graph, node: Node, service: str):
    client = node.create_client(Trigger, service)
    graph.spin_until(client.service_is_ready, what=f'{service} ready')
    future = client.call_async(Trigger.Request())
    graph.spin_until(future.done, what=f'{service} answered')
    return future.result()


def test_lockstep_one_step_per_command_with_reports(graph):
    w = graph.watcher()
    b = bridge(graph, world='maze', perturb_prob=0.0, max_steps=5, seed=2)
    stack = graph.ros.add(Stack(graph.ros.context))
    graph.spin_until(lambda: len(w.episodes) >= 2, what='two episodes')
    assert [e['seq'] for e in w.episodes[:2]] == [0, 1]
    first = w.episodes[0]
    assert first['outcome'] == 'timeout' and first['steps'] == 5 and first['final_cmd'] == STAY
    # Each published state got exactly one command: 5 steps + the terminal answer per episode.
    assert b.steps >= 12 and b.republished == 0
    assert stack.clock == sorted(stack.clock) and stack.clock[-1] > 0.0


def test_perturb_service_and_perturbation_reports(graph):
    w = graph.watcher()
    b = bridge(graph, world='maze', perturb_prob=0.0, seed=1, demand_direction=0,
               demand_cells=2)
    graph.ros.add(Stack(graph.ros.context))
    graph.spin_until(lambda: b.steps > 2, what='stepping')
    reply = call(graph, w.node, 'sim_bridge/perturb')
    assert reply.success
    graph.spin_until(lambda: w.perturbations, what='perturbation report')
    p = w.perturbations[0]
    assert p['seq'] == 0 and p['kind'] == 'impulse'
    assert p['after'] == [p['before'][0] - 2, p['before'][1]]
    assert set(p) >= {'seq', 'stamp', 'episode', 'step', 'before', 'after', 'extent',
                      'legitimate'}


def test_reset_service_starts_the_next_episode(graph):
    b = bridge(graph, world='maze', perturb_prob=0.0, seed=1)
    stack = graph.ros.add(Stack(graph.ros.context))
    graph.spin_until(lambda: b.steps > 2, what='stepping')
    episode = b.session.episode
    assert call(graph, stack, 'sim_bridge/reset').success
    assert b.session.episode == episode + 1


def test_commands_before_the_state_are_discarded(graph):
    b = bridge(graph, world='maze', perturb_prob=0.0, wait_for_subscribers=1, cmd_timeout=60.0)
    stack = graph.ros.add(Stack(graph.ros.context, answer=False))
    graph.spin_until(lambda: stack.states, what='first state')
    graph.spin_until(lambda: stack.pub.get_subscription_count() > 0, what='cmd matched')
    # Two commands answer the state at once (this thread publishes both before it spins the
    # bridge): the first steps the world, the second was published before the state it would
    # answer and must not step the world a second time.
    stack.pub.publish(Int32(data=STAY))
    stack.pub.publish(Int32(data=STAY))
    graph.spin_until(lambda: b.discarded >= 1 and len(stack.states) >= 2,
                     what='a discarded command and the second state')
    assert len(stack.states) == 2 and b.steps == 1 and b.discarded == 1  # both were taken


class Stopper(Node):
    """Plays a supervisor before its first state: the stop command at 10 Hz, then answers."""

    def __init__(self, context) -> None:
        super().__init__('stopper', context=context)
        self.pub = self.create_publisher(Int32, 'cmd', 10)
        self.sent: list[float] = []
        self.first_state: float | None = None
        self.create_subscription(Float64MultiArray, 'state', self._on_state, 100)
        self.timer = self.create_timer(0.1, self._stop)

    def _stop(self) -> None:
        self.sent.append(time.monotonic())
        self.pub.publish(Int32(data=STAY))

    def _on_state(self, msg) -> None:
        if self.first_state is None:
            self.first_state = time.monotonic()
            self.timer.cancel()
        self.pub.publish(Int32(data=STAY))


def test_the_first_state_follows_a_stop_when_stops_come_before_it(graph):
    """A supervisor's stop sent just after the first state must not be taken as its answer."""
    b = bridge(graph, world='maze', perturb_prob=0.0, start_delay=0.3)
    stopper = graph.ros.add(Stopper(graph.ros.context))
    graph.spin_until(lambda: b.steps >= 3, what='three steps')
    assert b.started_on_cmd and b.discarded >= 1
    # the first state left right after a stop came in, so well before the next stop is due
    last_stop = max(t for t in stopper.sent if t <= stopper.first_state)
    assert stopper.first_state - last_stop < 0.05, stopper.first_state - last_stop


def test_without_commands_before_it_the_first_state_goes_out_on_the_timer(graph):
    b = bridge(graph, world='maze', perturb_prob=0.0)
    graph.ros.add(Stack(graph.ros.context))
    graph.spin_until(lambda: b.steps >= 1, what='a step')
    assert not b.started_on_cmd


def test_lockstep_republishes_when_no_command_comes(graph):
    b = bridge(graph, world='maze', cmd_timeout=0.2)
    stack = graph.ros.add(Stack(graph.ros.context, answer=False))
    graph.spin_until(lambda: len(stack.states) >= 3, what='republished states')
    assert b.republished >= 2 and b.steps == 0
    assert stack.states[0] == stack.states[1]


def test_fixed_rate_steps_without_commands(graph):
    b = bridge(graph, world='lander', lockstep=False, rate_hz=100.0, perturb_prob=0.0)
    stack = graph.ros.add(Stack(graph.ros.context, answer=False))
    graph.spin_until(lambda: len(stack.states) >= 20, what='states at the fixed rate')
    assert b.steps >= 19
    assert stack.states[-1][3] < stack.states[0][3]  # falling: noop is the stop command


@pytest.mark.parametrize('world, dim', [('maze', 2), ('lander', 8)])
def test_policy_answers_each_state(graph, world, dim):
    w = graph.watcher()
    pol = graph.ros.add(PolicyNode(context=graph.ros.context,
                                   parameter_overrides=graph.overrides({'world': world})))
    pub = w.node.create_publisher(Float64MultiArray, 'state', 10)
    graph.spin_until(lambda: pub.get_subscription_count() > 0, what='policy subscribed')
    state = [10.0, 10.0] if world == 'maze' else [0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    for _ in range(3):
        pub.publish(Float64MultiArray(data=state))
    pub.publish(Float64MultiArray(data=[1.0] * (dim + 1)))
    graph.spin_until(lambda: len(w.nominals) >= 4, what='nominal commands')
    assert pol.count == 4 and pol.rejected == 1
    assert w.nominals[-1] == (-1 if world == 'maze' else 0)
    assert len(set(w.nominals[:3])) == 1 and 0 <= w.nominals[0] < 4


def test_run_time_parameters(graph):
    from rclpy.parameter import Parameter

    b = bridge(graph, world='maze', perturb_prob=0.0).configure()
    ok = b.set_parameters([Parameter('perturb_prob', value=1.0),
                           Parameter('perturb_at_step', value=3)])
    assert all(r.successful for r in ok)
    assert b.session.params.perturb_prob == 1.0 and b.params.perturb_at_step == 3
    refused = b.set_parameters([Parameter('world', value='lander')])
    assert not refused[0].successful and b.params.world == 'maze'
    refused = b.set_parameters([Parameter('perturb_prob', value=2.0)])
    assert not refused[0].successful and b.session.params.perturb_prob == 1.0
