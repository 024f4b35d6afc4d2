"""Every node declares its parameters through one spec: over the real parameter service each
describes itself (text, range, read-only, QoS per topic) and refuses a bad value with a reason.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.paramspec import ParamSpec
from selfstab_ros.ros.recorder import PARAMETERS as RECORDER_PARAMETERS
from selfstab_ros.ros.recorder import RecorderNode
from selfstab_ros.ros.supervisor_node import SupervisorNode
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.testing import RosHarness
from sim_bridge import bridge_node, diffdrive_node, holonomic_node, policy_node

ROOT = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class Case:
    """A node, its spec, a ranged dynamic parameter with a bad value, and a QoS topic."""

    make: Any
    name: str
    specs: tuple[ParamSpec, ...]
    ranged: str
    bad: Any
    qos_topic: str
    overrides: tuple[tuple[str, Any], ...] = ()


CASES = {
    'supervisor': Case(SupervisorNode, 'supervisor', supervisor_params.PARAMETERS, 'rate_hz',
                       0.0, 'state', (('autostart', False),)),
    'recorder': Case(RecorderNode, 'recorder', RECORDER_PARAMETERS, 'qos_depth', 0,
                     'diagnostics'),
    'sim_bridge': Case(bridge_node.SimBridgeNode, 'sim_bridge', bridge_node.PARAMETERS,
                       'perturb_prob', 1.5, 'perturbations', (('autostart', False),)),
    'policy': Case(policy_node.PolicyNode, 'policy', policy_node.PARAMETERS, 'seed', -1,
                   'nominal', (('autostart', False),)),
    'holonomic_base': Case(holonomic_node.HolonomicBridgeNode, 'holonomic_base',
                           holonomic_node.BASE_PARAMETERS, 'rate_hz', 0.0, 'odom'),
    'wander': Case(holonomic_node.WanderNode, 'wander', holonomic_node.WANDER_PARAMETERS,
                   'cruise', -1.0, 'cmd_vel'),
    'diffdrive_base': Case(diffdrive_node.DiffDriveBaseNode, 'diffdrive_base',
                           diffdrive_node.BASE_PARAMETERS, 'rate_hz', 0.0, 'odom'),
    'waypoint_driver': Case(diffdrive_node.WaypointDriverNode, 'waypoint_driver',
                            diffdrive_node.DRIVER_PARAMETERS, 'cruise', -1.0, 'cmd_vel'),
}


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    harness = RosHarness()
    yield harness
    harness.close()


def build(ros: RosHarness, case: Case, tmp_path: Path, **params: Any) -> Any:
    values = dict(case.overrides, **params)
    if case.make is RecorderNode:
        values.setdefault('output', str(tmp_path / 'run.mcap'))
    return ros.add(case.make(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()]))


def call(ros: RosHarness, future: Any) -> Any:
    ros.spin_until(future.done, what='the parameter service to answer')
    return future.result()


@pytest.mark.parametrize('key', list(CASES))
def test_node_describes_its_spec_and_refuses_bad_values_over_the_service(ros, tmp_path, key):
    case = CASES[key]
    build(ros, case, tmp_path)
    client_node = ros.add(Node('param_client', context=ros.context))
    client = AsyncParameterClient(client_node, case.name)
    ros.spin_until(lambda: client.services_are_ready(), what='parameter services')
    names = [s.name for s in case.specs]
    listed = call(ros, client.list_parameters()).result.names
    assert set(names) <= set(listed)
    described = call(ros, client.describe_parameters(names)).descriptors
    by_name = {d.name: d for d in described}
    for s in case.specs:
        d = by_name[s.name]
        assert d.description == s.description and d.read_only == s.read_only, s.name
    ranged = next(s for s in case.specs if s.name == case.ranged)
    d = by_name[case.ranged]
    bounds = (d.integer_range or d.floating_point_range)[0]
    assert (bounds.from_value, bounds.to_value) == (ranged.low, ranged.high)
    for field in ('reliability', 'depth', 'durability'):
        assert by_name[f'qos.{case.qos_topic}.{field}'].read_only
    assert by_name[f'qos.{case.qos_topic}.depth'].type == ParameterType.PARAMETER_INTEGER

    bad = call(ros, client.set_parameters([Parameter(case.ranged, value=case.bad)]))
    assert not bad.results[0].successful and bad.results[0].reason
    if ranged.read_only:
        assert 'read-only' in bad.results[0].reason or 'read only' in bad.results[0].reason
    qos = call(ros, client.set_parameters([Parameter(f'qos.{case.qos_topic}.depth', value=5)]))
    assert not qos.results[0].successful  # QoS is fixed once the topics exist


@pytest.mark.parametrize('key', list(CASES))
def test_a_bad_override_is_one_line_naming_the_parameter_and_value(ros, tmp_path, key):
    case = CASES[key]
    name = f'qos.{case.qos_topic}.reliability'
    with pytest.raises(ConfigError) as err:
        build(ros, case, tmp_path, **{name: 'sometimes'})
    assert str(err.value) == (f"{name} must be one of ['reliable', 'best_effort'], "
                              "got 'sometimes'")


def test_a_qos_override_reaches_the_topic(ros, tmp_path):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    node = build(ros, CASES['sim_bridge'], tmp_path, **{
        'qos.episodes.reliability': 'best_effort', 'qos.episodes.durability': 'transient_local',
        'qos.episodes.depth': 7})
    infos = node.get_publishers_info_by_topic('/episodes')
    assert len(infos) == 1
    qos = infos[0].qos_profile
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    episodes = next(p for p in node.publishers if p.topic_name == '/episodes')
    assert episodes.qos_profile.depth == 7  # the graph does not report a depth


def test_building_the_bridge_and_policy_is_cheap_and_a_bad_file_fails_at_configure(ros,
                                                                                 tmp_path):
    bridge = build(ros, CASES['sim_bridge'], tmp_path, layout='no_such_layout')
    assert bridge.world is None and bridge.session is None and not bridge.configured
    with pytest.raises(ConfigError, match="no maze layout named 'no_such_layout'"):
        bridge.configure()
    missing = tmp_path / 'missing_qtable.npz'
    policy = build(ros, CASES['policy'], tmp_path, model_path=str(missing))
    assert policy.policy is None
    with pytest.raises(ConfigError) as err:
        policy.configure()
    assert str(err.value) == f'cannot find {missing}: looked in {missing}'
    fine = ros.add(policy_node.PolicyNode('policy_ok', context=ros.context, parameter_overrides=[
        Parameter('autostart', value=False)]))
    assert fine.configure().policy is not None  # the shipped Q-table, found by the lookup


def test_the_docs_tables_match_the_specs():
    from selfstab_ros.paramspec import table
    supervisor_doc = (ROOT / 'docs' / 'supervisor.md').read_text(encoding='utf-8')
    assert table(supervisor_params.PARAMETERS) in supervisor_doc
    assert table(RECORDER_PARAMETERS) in supervisor_doc or table(RECORDER_PARAMETERS) in (
        ROOT / 'docs' / 'recording.md').read_text(encoding='utf-8')
    sim_doc = (ROOT / 'docs' / 'sim.md').read_text(encoding='utf-8')
    for specs in (bridge_node.PARAMETERS, policy_node.PARAMETERS,
                  holonomic_node.BASE_PARAMETERS, holonomic_node.WANDER_PARAMETERS,
                  diffdrive_node.BASE_PARAMETERS, diffdrive_node.DRIVER_PARAMETERS):
        assert table(specs) in sim_doc


def test_main_exits_2_with_one_line_for_a_bad_layout_or_model_path(tmp_path):
    import os
    import subprocess
    import sys
    cases = {'sim_bridge.bridge_node': ('layout:=nope', "sim_bridge: no maze layout named "
                                        "'nope': cannot find config/maze_nope.txt: looked in "),
             'sim_bridge.policy_node': (f'model_path:={tmp_path / "x.npz"}',
                                        f'policy: cannot find {tmp_path / "x.npz"}: looked in '
                                        f'{tmp_path / "x.npz"}')}
    for module, (param, line) in cases.items():
        out = subprocess.run([sys.executable, '-m', module, '--ros-args', '-p', param],
                             capture_output=True, text=True, timeout=60, cwd=tmp_path,
                             env=dict(os.environ))
        errors = [e for e in out.stderr.splitlines() if not e.startswith('pybullet build')]
        assert out.returncode == 2 and len(errors) == 1 and errors[0].startswith(line), (
            out.stderr)


X_ONLY = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
LANDER_MODEL = ROOT / 'config' / 'models' / 'lander_gym_safety.npz'


def test_the_metric_reaches_the_node_over_the_parameter_service_and_is_fixed(ros, tmp_path):
    from rclpy.lifecycle import TransitionCallbackReturn

    from selfstab_ros.core.metrics import Metric
    node = build(ros, CASES['supervisor'], tmp_path, model_path=str(LANDER_MODEL),
                 metric='euclidean', metric_weights=X_ONLY,
                 safe_low=[-0.4] + [-float('inf')] * 7, safe_high=[0.4] + [float('inf')] * 7)
    client = AsyncParameterClient(ros.add(Node('param_client', context=ros.context)),
                                  'supervisor')
    ros.spin_until(lambda: client.services_are_ready(), what='parameter services')
    got = call(ros, client.get_parameters(['metric', 'metric_weights'])).values
    assert got[0].string_value == 'euclidean' and list(got[1].double_array_value) == X_ONLY
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert node.model.metric == Metric(2.0, tuple(X_ONLY))
    assert node.model.distance_to_safety([0.7, 1.3, 0.5, -0.7, 0.3, -0.2, 1.0, 0.0]) == \
        pytest.approx(0.7 - 0.4)
    # a model parameter, read-only like safe_low: a runtime change is refused with the reason
    change = Parameter('metric_weights', value=[0.0, 1.0] + [0.0] * 6)
    res = call(ros, client.set_parameters([change]))
    assert not res.results[0].successful and 'read-only' in res.results[0].reason
    assert node.model.metric == Metric(2.0, tuple(X_ONLY))


@pytest.mark.parametrize('weights', [[1.0, float('nan')] + [0.0] * 6, [1.0, -1.0] + [0.0] * 6,
                                     [0.0] * 8])
def test_a_bad_metric_weight_is_refused_at_start_with_one_line(ros, tmp_path, weights):
    with pytest.raises(ConfigError) as err:
        build(ros, CASES['supervisor'], tmp_path, metric_weights=weights)
    message = str(err.value)
    assert message.startswith('metric_weights must be finite and >= 0 with one > 0, got [')
    assert '\n' not in message


def test_weights_that_do_not_fit_the_model_leave_the_node_unconfigured(ros, tmp_path):
    from rclpy.lifecycle import TransitionCallbackReturn
    node = build(ros, CASES['supervisor'], tmp_path, model_path=str(LANDER_MODEL),
                 metric_weights=[1.0, 0.0])
    assert node.trigger_configure() != TransitionCallbackReturn.SUCCESS
    assert node.model is None
    assert 'metric_weights needs 8 values' in node.status()[1]


def test_the_supervisor_exits_2_with_one_line_for_a_bad_metric_weight(tmp_path):
    import os
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-m', 'selfstab_ros.ros.supervisor_node', '--ros-args',
                          '-p', 'metric_weights:=[1.0, -0.5]'], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path, env=dict(os.environ))
    errors = [e for e in out.stderr.splitlines() if not e.startswith('pybullet build')]
    assert out.returncode == 2 and errors == [
        'supervisor: metric_weights must be finite and >= 0 with one > 0, got [1.0, -0.5]'], (
        out.stderr)
