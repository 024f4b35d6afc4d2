"""The fleet host in this process: namespaces, shared models, the executor under fleet load."""
from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.ros.fleet import (
    DIAGNOSTICS,
    EXECUTORS,
    Fleet,
    SharedModels,
    robot_namespaces,
)
from selfstab_ros.testing import maze_like_model, spin_executor_until

STOP = -1


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def robot_params(model: Path, **extra) -> list[Parameter]:
    values = {'model_path': str(model), 'trigger': 'state', 'rate_hz': 10.0,
              'state_timeout': 0.5, 'nominal_timeout': 3600.0, 'strategy': 'greedy',
              'qos.state.depth': 1000, 'qos.cmd.depth': 1000, **extra}
    return [Parameter(k, value=v) for k, v in values.items()]


def spin_until(executor, predicate, timeout=30.0, what='condition'):
    return spin_executor_until(executor, predicate, timeout, what)


def test_robot_namespaces_are_absolute_and_checked():
    assert robot_namespaces(['r0', '/r1', 'site_a/r2/']) == ['/r0', '/r1', '/site_a/r2']
    for bad, why in (([], 'empty'), (['r0', '/r0'], 'twice'), (['0r'], 'namespace'),
                     (['r-1'], 'namespace'), (['/'], 'namespace')):
        with pytest.raises(ConfigError, match=why):
            robot_namespaces(bad)


def test_shared_models_load_once_and_learning_gets_a_copy(tmp_path):
    path = str(maze_like_model(tmp_path / 'grid.npz'))
    models = SharedModels()
    a, b = models(path), models(path)
    assert a is b and models.loads == 1 and models.files == 1
    private = models(path, private=True)
    assert private is not a and models.loads == 2


def test_fleet_shares_a_read_only_model_and_copies_it_for_a_learner(context, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    names = ['r0', 'r1', 'r2']
    fleet = Fleet(context, robots=names, robot_overrides={
        f'/{n}': robot_params(model, learning=(n == 'r2'), state_timeout=30.0) for n in names})
    # r1's inputs come over DDS, as on a robot
    harness = Node('r1_stack', context=context)
    state_pub = harness.create_publisher(Float64MultiArray, '/r1/state', 10)
    nominal_pub = harness.create_publisher(Int32, '/r1/nominal_cmd', 10)
    cmds: list[int] = []
    harness.create_subscription(Int32, '/r1/cmd', lambda m: cmds.append(m.data), 100)
    executor = fleet.make_executor()
    executor.add_node(harness)

    def send(nominal: int, state: list[float]) -> None:
        # the state trigger pairs a state with the nominal held: the nominal first, then it
        before, n = r1.arbiter.nominal_ns, len(cmds)
        nominal_pub.publish(Int32(data=nominal))
        spin_until(executor, lambda: r1.arbiter.nominal_ns != before, what='the nominal')
        state_pub.publish(Float64MultiArray(data=state))
        # its answer (not a stop of the watchdog, which runs until the first state)
        spin_until(executor, lambda: any(c != STOP for c in cmds[n:]), what='the cmd')

    try:
        r0, r1, r2 = (fleet.robots[f'/{n}'] for n in names)
        spin_until(executor, lambda: all(r.active for r in fleet.robots.values())
                   and state_pub.get_subscription_count() > 0
                   and nominal_pub.get_subscription_count() > 0
                   and harness.count_publishers('/r1/cmd') > 0, what='autostart, discovery')
        assert r0.get_fully_qualified_name() == '/r0/supervisor'
        assert r0.model.omega is r1.model.omega  # one model, read by both
        assert r2.model.omega is not r0.model.omega  # the learner's own copy
        assert fleet.models.loads == 2
        # ~/learn later on a sharing robot, in the middle of a recovery: it leaves the shared
        # model for a copy at once, and what it learns never reaches the others.
        before = int(r0.model.omega.transitions.sum())
        send(3, [8.0, 3.0])
        assert r1.arbiter.recovering and cmds[-1] not in (3, STOP)  # a nudge, not W
        r1.set_parameters([Parameter('learning', value=True)])
        assert r1.arbiter.learning
        assert r1.model.omega is not r0.model.omega
        assert r1.arbiter.stabilizer.model is r1.model
        for col in (4.0, 5.0, 6.0, 7.0):
            send(2, [8.0, col])
        assert r1.arbiter.learned > 0
        assert int(r1.model.omega.transitions.sum()) > before
        assert int(r0.model.omega.transitions.sum()) == before
    finally:
        executor.remove_node(harness)
        harness.destroy_node()
        executor.shutdown()
        fleet.destroy_node()


@pytest.mark.parametrize('kind', EXECUTORS)
def test_executor_under_fleet_load_answers_every_state_then_watchdogs_stop(context, tmp_path,
                                                                          kind):
    """20 robots at 50 Hz for 2 s from a publisher thread, spun by ``spin_once`` as main does.

    Every state of every robot gets its cmd (the i-th answers the i-th, in order), and when the
    states stop every robot's watchdog timer publishes the stop command: the executor fires
    subscriptions and timers of many nodes while another thread publishes.
    """
    model = maze_like_model(tmp_path / 'grid.npz')
    names = [f'r{i}' for i in range(20)]
    fleet = Fleet(context, robots=names, executor=kind,
                  robot_overrides={f'/{n}': robot_params(model, state_timeout=1.0)
                                   for n in names})
    harness = Node('load', context=context)
    states = {n: harness.create_publisher(Float64MultiArray, f'/{n}/state', 1000) for n in names}
    nominals = {n: harness.create_publisher(Int32, f'/{n}/nominal_cmd', 10) for n in names}
    cmds: dict[str, list[int]] = {n: [] for n in names}
    for n in names:
        harness.create_subscription(Int32, f'/{n}/cmd',
                                    lambda m, n=n: cmds[n].append(m.data), 1000)
    executor = fleet.make_executor()
    executor.add_node(harness)
    try:
        spin_until(executor, lambda: all(
            states[n].get_subscription_count() and harness.count_publishers(f'/{n}/cmd')
            for n in names) and all(r.active for r in fleet.robots.values()), what='discovery')
        for i, n in enumerate(names):
            nominals[n].publish(Int32(data=i % 4))
        prime = Float64MultiArray(data=[8.0, 8.0])

        def primed() -> bool:
            for i, n in enumerate(names):
                if not cmds[n] or cmds[n][-1] != i % 4:
                    states[n].publish(prime)
            return all(cmds[n] and cmds[n][-1] == i % 4 for i, n in enumerate(names))

        spin_until(executor, primed, what='every robot passing its nominal through')
        for n in names:
            cmds[n].clear()
        count, done = 100, threading.Event()

        def publish() -> None:
            msg = Float64MultiArray(data=[8.0, 8.0])
            start = time.monotonic()
            for k in range(count):
                time.sleep(max(0.0, start + k * 0.02 - time.monotonic()))  # 50 Hz, a pace
                for n in names:
                    states[n].publish(msg)
            done.set()

        thread = threading.Thread(target=publish)
        thread.start()
        while not done.is_set():
            executor.spin_once(timeout_sec=0.05)
        thread.join()
        spin_until(executor, lambda: all(len(c) >= count for c in cmds.values()),
                   what=f'{count} cmds per robot')
        for i, n in enumerate(names):
            assert cmds[n][:count] == [i % 4] * count, (n, cmds[n][:count])
        spin_until(executor, lambda: all(STOP in c[count:] for c in cmds.values()),
                   what='a watchdog stop on every robot')
    finally:
        executor.remove_node(harness)
        harness.destroy_node()
        executor.shutdown()
        fleet.destroy_node()


def test_a_robot_whose_model_does_not_load_stays_stopped_alone(context, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    fleet = Fleet(context, robots=['r0', 'r1'], robot_overrides={
        '/r0': robot_params(model), '/r1': robot_params(tmp_path / 'missing.npz')})
    executor = fleet.make_executor()
    try:
        r0, r1 = fleet.robots['/r0'], fleet.robots['/r1']
        spin_until(executor, lambda: r0.active, what='r0 autostart')
        # r1's autostart is its own: wait for its configure to have tried the model
        spin_until(executor, lambda: 'cannot load the model' in r1.arbiter.status,
                   what='r1 refusing its model')
        assert not r1.active and r1.model is None
        assert 'cannot load the model' in r1.arbiter.status
        assert r1.status()[0] == DiagnosticStatus.ERROR
    finally:
        executor.shutdown()
        fleet.destroy_node()


def test_robots_timers_are_one_shared_timer_per_period(context, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    names = ['r0', 'r1', 'r2']
    fleet = Fleet(context, robots=names, robot_overrides={
        f'/{n}': robot_params(model, rate_hz=20.0 if n == 'r2' else 10.0,
                              diagnostics_period=1.0) for n in names})
    executor = fleet.make_executor()
    try:
        # watchdogs at 0.1 s (two robots) and 0.05 s (one), diagnostics at 1 s (all three)
        assert fleet.timers.periods == {0.05: 1, 0.1: 2, 1.0: 3}
        assert len(list(fleet.node.timers)) == 3
        r0, r1, r2 = (fleet.robots[f'/{n}'] for n in names)
        # a robot's rate change moves its watchdog to that period's timer
        r1.set_parameters([Parameter('rate_hz', value=20.0)])
        assert fleet.timers.periods == {0.05: 2, 0.1: 1, 1.0: 3}
        spin_until(executor, lambda: all(r.active for r in fleet.robots.values()),
                   what='autostart')

        # One robot's watchdog raises: that robot reports it and stops; the others' run on.
        ticks = {n: 0 for n in names}

        def counting(robot, name, fail=False):
            original = robot._on_timer

            def tick():
                ticks[name] += 1
                if fail:
                    raise RuntimeError('injected watchdog fault')
                original()
            return tick
        for robot, name in ((r0, 'r0'), (r1, 'r1'), (r2, 'r2')):
            for member in fleet.timers._groups[int(robot._timer.timer_period_ns)][1]:
                if member.robot is robot and member.callback == robot._on_timer:
                    member.callback = counting(robot, name, fail=name == 'r1')
        spin_until(executor, lambda: min(ticks.values()) >= 5, what='watchdog ticks')
        assert r1.errors >= 5 and r0.errors == 0 and r2.errors == 0
        fleet.timers.remove_robot(r2)
        assert fleet.timers.periods == {0.05: 1, 0.1: 1, 1.0: 2}
    finally:
        executor.shutdown()
        fleet.destroy_node()
    assert fleet.timers.periods == {}


@pytest.mark.parametrize('diagnostics', DIAGNOSTICS)
def test_every_robots_status_on_diagnostics_batched_or_per_robot(context, tmp_path,
                                                                   diagnostics):
    """Batched: one array per period holds every robot's status; a status that raises is
    reported on its robot and left out of that array only. Per robot: one message each."""
    model = maze_like_model(tmp_path / 'grid.npz')
    names = ['r0', 'r1', 'r2']
    fleet = Fleet(context, robots=names, diagnostics=diagnostics, robot_overrides={
        f'/{n}': robot_params(model, diagnostics_period=0.05) for n in names})
    harness = Node('diag_listener', context=context)
    arrays: list[list[str]] = []
    harness.create_subscription(DiagnosticArray, '/diagnostics',
                                lambda m: arrays.append([s.name for s in m.status]), 100)
    executor = fleet.make_executor()
    executor.add_node(harness)
    wanted = {f'/{n}/supervisor: self-stabilization' for n in names}
    try:
        r0, r1, r2 = (fleet.robots[f'/{n}'] for n in names)
        spin_until(executor, lambda: all(r.active for r in fleet.robots.values())
                   and len(arrays) >= 6, what='autostart, diagnostics')
        publishers = harness.count_publishers('/diagnostics')
        if diagnostics == 'batched':
            assert publishers == 1 and fleet.timers.diagnostics_published > 0
            spin_until(executor, lambda: set(arrays[-1]) == wanted, what='a full array')
            assert all(len(a) == len(set(a)) for a in arrays)
            # r1's status fails: only r1 counts an error and drops out of the array
            r1.arbiter = None  # its status reads the arbiter
            count = len(arrays)
            spin_until(executor, lambda: len(arrays) >= count + 3, what='three more arrays')
            assert set(arrays[-1]) == wanted - {'/r1/supervisor: self-stabilization'}
            assert r1.errors > 0 and r0.errors == 0 and r2.errors == 0
        else:
            assert publishers == 3 and fleet.timers.diagnostics_published == 0
            assert all(len(a) == 1 for a in arrays)
            spin_until(executor, lambda: {a[0] for a in arrays} == wanted,
                       what="every robot's own message")
    finally:
        executor.remove_node(harness)
        harness.destroy_node()
        executor.shutdown()
        fleet.destroy_node()
