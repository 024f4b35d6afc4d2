"""A real node run recorded to MCAP, then the what-if: the same cmds, from the log alone.

Three robots: the grid (Int32, paired trigger, the field strategy), the lander (8-D state,
timer trigger, safe_low/safe_high, nudge period 10 with the nominal between nudges) and an
Odometry/Twist robot with quantized state (state trigger, twist passthrough). Each run is a
real SupervisorNode and a real RecorderNode over DDS; the what-if then feeds the recorded
messages to the same arbiter and matches every recorded cmd, once with the parameters and model
the node recorded on its ~/config (no params file, no model given) and once with the node's
--params-file, which then agrees with what the log says the node ran.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if
from selfstab_ros.ros.recorder import RecorderNode
from selfstab_ros.ros.supervisor_node import SupervisorNode
from selfstab_ros.testing import (
    GRID_MOVES,
    GRID_TWISTS,
    RosHarness,
    maze_like_model,
    twist_commands,
)

ROOT = Path(__file__).resolve().parents[3]
STEPS = 200


def params_file(tmp_path: Path, base: str | None, **overrides) -> Path:
    doc = yaml.safe_load((ROOT / 'config' / base).read_text()) if base else {
        '/**': {'ros__parameters': {}}}
    # safe_dump writes N unquoted, which rcl reads as a boolean: leave actions to the model
    doc['/**']['ros__parameters'].pop('actions', None)
    doc['/**']['ros__parameters'].update(overrides)
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def record_run(tmp_path: Path, params: Path, state_cls, nominal_cls, cmd_cls, step,
               on_end=None, follow_cmd: bool = False, at_step=None) -> Path:
    """Run the node from ``params`` with a recorder; ``step(k, last_cmd)`` gives (nominal,
    state) messages for control step k, every 20 ms, or (``follow_cmd``, a simulator stepped
    by the supervisor's timer) right after each cmd; ``at_step[k](node)`` runs before step k.
    Returns the recording."""
    ros = RosHarness()
    out = tmp_path / 'run.mcap'
    try:
        sup = ros.add(SupervisorNode(context=ros.context, namespace='/agree', cli_args=[
            '--ros-args', '--params-file', str(params)]))
        ros.spin_until(lambda: sup.active, what='autostart')
        types = [f'state={state_cls.__module__.split(".")[0]}/msg/{state_cls.__name__}',
                 f'nominal_cmd={nominal_cls.__module__.split(".")[0]}/msg/{nominal_cls.__name__}',
                 f'cmd={cmd_cls.__module__.split(".")[0]}/msg/{cmd_cls.__name__}',
                 'supervisor_events=std_msgs/msg/String']
        rec = ros.add(RecorderNode(context=ros.context, namespace='/agree', parameter_overrides=[
            Parameter('output', value=str(out)), Parameter('status_period', value=0.0),
            Parameter('topics', value=['state', 'nominal_cmd', 'cmd', 'supervisor_events',
                                       'supervisor/config']),
            Parameter('types', value=[*types, 'supervisor/config=std_msgs/msg/String'])]))
        driver = ros.add(Node('driver', namespace='/agree', context=ros.context))
        state_pub = driver.create_publisher(state_cls, 'state', 10)
        nominal_pub = driver.create_publisher(nominal_cls, 'nominal_cmd', 10)
        cmds: list = []
        started = [False]

        def on_cmd(msg) -> None:
            cmds.append(msg)
            if follow_cmd and started[0]:
                tick()
        driver.create_subscription(cmd_cls, 'cmd', on_cmd, 100)
        ros.spin_until(lambda: state_pub.get_subscription_count() >= 2
                       and nominal_pub.get_subscription_count() >= 2
                       and len(cmds) > 2, what='discovery')
        ticker = {'k': 0}

        def tick() -> None:
            if ticker['k'] >= STEPS:
                return
            if at_step and ticker['k'] in at_step:
                at_step[ticker['k']](sup)
            nominal, state = step(ticker['k'], cmds[-1] if cmds else None)
            nominal_pub.publish(nominal)
            state_pub.publish(state)
            ticker['k'] += 1
        if follow_cmd:
            started[0] = True
        else:
            driver.create_timer(0.02, tick)
        ros.spin_until(lambda: ticker['k'] >= STEPS, timeout=60, what='the run')
        n = len(cmds)
        ros.spin_until(lambda: len(cmds) >= n + 3, what='the last cmds')
        rec.close()
        if on_end is not None:
            on_end(sup)
    finally:
        ros.close()
    return out


def what_if(run: Path, params: Path):
    """The what-if from the log alone, and with the params file: the same commands."""
    alone = run_what_if(run)
    assert alone.parameters_from.startswith('the supervisor config recorded in the log')
    assert not any('differs' in w or 'is not the one' in w for w in alone.warnings)
    with_file = run_what_if(run, None, WhatIfConfig(params_file=str(params)))
    assert not any('differs from what' in w for w in with_file.warnings), with_file.warnings
    assert with_file.published == alone.published
    return alone


def agreement(result) -> float:
    return result.reproduced_cmds / max(result.recorded_cmds, 1)


def check(result, label: str) -> None:
    print(f'{label}: {result.reproduced_cmds}/{result.recorded_cmds} recorded cmds reproduced '
          f'({100 * agreement(result):.2f}%), {len(result.disagreements)} disagreements, '
          f'{result.other_order_cmds} with inputs within the order window in the other order; '
          f'interventions {len(result.interventions())}, recoveries {result.recoveries}')
    for x in result.disagreements[:10]:
        print(f'  t={x.time:.3f} recorded {x.recorded} what-if {x.what_if}: {x.reason}')
    assert result.recorded_cmds > STEPS * 0.9
    assert all(x.reason for x in result.disagreements)  # each one accounted for
    assert agreement(result) >= 0.98, result.to_text()  # measured 99-100%


def test_grid_robot_run_is_reproduced(tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    params = params_file(tmp_path, 'supervisor_grid.yaml', model_path=str(model),
                         trigger='paired', state_timeout=1.0, nominal_timeout=1.0)
    rng = np.random.default_rng(1)
    cell = [8, 8]

    def step(k, last):
        if last is not None and last.data in GRID_MOVES:
            dr, dc = GRID_MOVES[last.data]
            cell[0], cell[1] = min(max(cell[0] + dr, 1), 20), min(max(cell[1] + dc, 1), 20)
        if rng.random() < 0.05:
            dr, dc = GRID_MOVES[int(rng.integers(0, 4))]
            n = int(rng.integers(2, 6))
            cell[0], cell[1] = min(max(cell[0] + n * dr, 0), 21), min(max(cell[1] + n * dc, 0), 21)
        return (Int32(data=int(rng.integers(0, 4))),
                Float64MultiArray(data=[float(cell[0]), float(cell[1])]))
    run = record_run(tmp_path, params, Float64MultiArray, Int32, Int32, step)
    result = what_if(run, params)
    check(result, 'grid (paired)')
    assert result.recoveries['started'] > 3


def test_lander_run_is_reproduced(tmp_path):
    params = params_file(tmp_path, 'supervisor_lander.yaml',
                         model_path=str(ROOT / 'config' / 'models' / 'lander_gym_safety.npz'))
    # The timer trigger sends the latest nominal the node has taken. The what-if knows only
    # when the recorder got each message, and tries other orders within its 10 ms window.
    # A host that stalls this one-process executor for longer lets the node take a nominal
    # later than it was logged, which nothing in the log shows (once, on a slow shared host:
    # 85% over a one-second stretch). So such a run is recorded once more; two in a row fail.
    for attempt in (1, 2):
        rng = np.random.default_rng(2)
        s = np.zeros(8)
        s[1] = 1.0

        def step(k, last, rng=rng, s=s):
            s[0] += rng.normal(0, 0.02) + (rng.choice([-0.6, 0.6]) if rng.random() < 0.06
                                           else 0)
            s[0] *= 0.97
            s[1] = max(0.0, s[1] - 0.003)
            s[2:6] = rng.normal(0, 0.1, 4)
            return Int32(data=int(rng.integers(0, 4))), Float64MultiArray(data=s.tolist())
        folder = tmp_path / f'run{attempt}'
        folder.mkdir()
        run = record_run(folder, params, Float64MultiArray, Int32, Int32, step,
                         follow_cmd=True)
        result = what_if(run, params)
        if agreement(result) >= 0.98:
            break
        print(f'lander (timer), run {attempt}: {100 * agreement(result):.2f}% of the cmd '
              'stream reproduced; recorded again')
    check(result, 'lander (timer)')
    assert result.recoveries['started'] > 0


def test_odometry_twist_robot_with_quantized_state_is_reproduced(tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    twists = GRID_TWISTS
    commands = twist_commands(hold=False)
    params = params_file(tmp_path, None, model_path=str(model), trigger='state',
                         state_type='odometry',
                         state_fields=['pose.pose.position.x', 'pose.pose.position.y'],
                         state_cell_size=[0.5], nominal_type='twist', cmd_type='twist',
                         strategy='field', max_nudges=200,
                         state_timeout=1.0, nominal_timeout=1.0, commands=commands)
    rng = np.random.default_rng(3)
    pos = [4.0, 4.0]
    by_twist = {v: GRID_MOVES[i] for i, v in enumerate(twists.values())}

    def step(k, last):
        if last is not None:
            move = by_twist.get((last.linear.x, last.angular.z))
            if move is not None:
                pos[0] += 0.5 * move[0]
                pos[1] += 0.5 * move[1]
        if rng.random() < 0.05:
            pos[0] += float(rng.choice([-2.0, 2.0]))
        odom = Odometry()
        odom.header.frame_id = 'odom'
        odom.header.stamp.sec, odom.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
        odom.pose.pose.position.x, odom.pose.pose.position.y = pos
        odom.pose.pose.orientation.w = 1.0
        nominal = Twist()
        if rng.random() < 0.2:  # idle: no action's twist, passed through, never learned
            nominal.linear.x = 0.0
        else:
            nominal.linear.x, nominal.angular.z = twists['NSEW'[int(rng.integers(0, 4))]]
        return nominal, odom
    run = record_run(tmp_path, params, Odometry, Twist, Twist, step)
    result = what_if(run, params)
    check(result, 'odometry/twist (state, cell 0.5 m)')
    assert not any(math.isnan(v) for v in result.distance_to_safety)


def test_a_parameter_changed_during_the_run_is_applied_when_the_log_says(tmp_path):
    """~/enable off, then the greedy strategy, mid-run: the node's ~/config says so in the log,
    and the what-if applies each change when it came; without them it would disagree."""
    model = maze_like_model(tmp_path / 'grid.npz')
    params = params_file(tmp_path, 'supervisor_grid.yaml', model_path=str(model),
                         trigger='paired', state_timeout=1.0, nominal_timeout=1.0)
    rng = np.random.default_rng(5)
    cell = [8, 8]

    def step(k, last):
        if last is not None and last.data in GRID_MOVES:
            dr, dc = GRID_MOVES[last.data]
            cell[0], cell[1] = min(max(cell[0] + dr, 1), 20), min(max(cell[1] + dc, 1), 20)
        if k % 25 == 10:  # a shove out of Z every 25 steps
            cell[0] = min(max(cell[0] + int(rng.choice([-4, 4])), 1), 20)
        return (Int32(data=int(rng.integers(0, 4))),
                Float64MultiArray(data=[float(cell[0]), float(cell[1])]))

    def setting(name, value):
        return lambda node: node.set_parameters([Parameter(name, value=value)])
    run = record_run(tmp_path, params, Float64MultiArray, Int32, Int32, step, at_step={
        70: setting('enabled', False), 130: setting('enabled', True),
        150: setting('strategy', 'greedy')})
    result = run_what_if(run)
    check(result, 'grid (paired), parameters changed at steps 70, 130, 150')
    disabled = [k for k in range(result.steps) if result.reason[k].startswith('disabled')]
    assert 50 <= len(disabled) <= 70  # steps 70..129, as the recorded changes say
    frozen = run_what_if(run, None, WhatIfConfig(
        overrides=('enabled:=true', 'strategy:=field')))  # -p holds them against the changes
    assert not any(r.startswith('disabled') for r in frozen.reason)
    assert frozen.reproduced_cmds < frozen.recorded_cmds  # it nudges where the node did not


@pytest.mark.parametrize('seed', [0])
def test_params_file_alone_builds_what_the_node_builds(tmp_path, seed):
    from selfstab_ros.supervisor import prepare
    lander = prepare.from_params_file(ROOT / 'config' / 'supervisor_lander.yaml')
    assert lander.params.between_nudges == 'nominal' and lander.params.nudge_period == 1
    assert lander.params.strategy == 'shield' and lander.params.shield.horizon == 150
    assert lander.model.safe.high[0] == 0.4  # safe_high applied
    assert lander.stop_action == 0 and lander.commands['stop'] == 0


def test_learned_offline_equals_learned_online_from_the_same_stream(tmp_path):
    """A node learning online (grid, paired) and the what-if over its recording, learning
    through the same arbiter from the same --params-file: the same Omega and Psi."""
    start = maze_like_model(tmp_path / 'empty.npz', learned=False)
    online = tmp_path / 'online.npz'
    params = params_file(tmp_path, 'supervisor_grid.yaml', model_path=str(start),
                         save_path=str(online), trigger='paired', learning=True,
                         state_timeout=1.0, nominal_timeout=1.0)
    rng = np.random.default_rng(4)
    cell = [8, 8]

    def step(k, last):
        if last is not None and last.data in GRID_MOVES:
            dr, dc = GRID_MOVES[last.data]
            cell[0], cell[1] = min(max(cell[0] + dr, 6), 15), min(max(cell[1] + dc, 6), 15)
        return (Int32(data=int(rng.integers(0, 4))),
                Float64MultiArray(data=[float(cell[0]), float(cell[1])]))
    saved = {}

    def keep(sup):
        saved['model'] = sup.model
    run = record_run(tmp_path, params, Float64MultiArray, Int32, Int32, step, on_end=keep)
    result = run_what_if(run)  # learning: true, as the node's recorded config says
    live, offline = saved['model'], result.learned_model
    assert offline is not None and result.learned > 150
    print(f'learned online {int(live.omega.transitions.sum())} transitions, offline '
          f'{result.learned}; |Psi| {len(live.visited)} / {len(offline.visited)}; cmds '
          f'{result.matched_cmds}/{result.recorded_cmds}')
    assert np.array_equal(live.omega.counts, offline.omega.counts)
    assert np.array_equal(live.omega.transitions, offline.omega.transitions)
    assert sorted(map(tuple, live.visited.states.tolist())) == sorted(
        map(tuple, offline.visited.states.tolist()))
