"""The ``metric`` / ``metric_weights`` parameters, applied by prepare (pure, no ROS).

The node, the what-if, ``learn``, the twin and lander-eval all get the distance from
:func:`prepare.model_metric`; these tests build the supervision from parameter files as the
node would and read d_Z and greedy's nearest safe target off the prepared model.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare

ROOT = Path(__file__).resolve().parents[3]
LANDER_YAML = ROOT / 'config' / 'supervisor_lander.yaml'
GYM_MODEL = ROOT / 'config' / 'models' / 'lander_gym_safety.npz'
X_ONLY = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
INF = math.inf


def lander_file(tmp_path: Path, **values: object) -> Path:
    """Return the shipped lander YAML with the metric lines and ``values`` replacing its own."""
    drop = {'metric', 'metric_weights', *values}
    lines = [line for line in LANDER_YAML.read_text().splitlines()
             if not (line.startswith('    ') and not line.startswith('     ')
                     and line.split(':')[0].strip() in drop)]
    lines += [f'    {k}: {v}' for k, v in values.items()]
    path = tmp_path / 'supervisor.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return path


def test_the_lander_yaml_measures_d_z_and_greedys_target_on_x_alone():
    sup = prepare.from_params_file(LANDER_YAML)
    assert sup.params.metric_weights == X_ONLY
    model = sup.model
    assert model.metric == Metric(1.0, X_ONLY)
    # only x outside Z (|x| <= 0.4): d_Z = |x| - lambda, whatever the other values are
    for x in (0.7, -0.9, 0.41):
        state = [x, 1.3, 0.5, -0.7, 0.3, -0.2, 1.0, 0.0]
        assert model.distance_to_safety(state) == pytest.approx(abs(x) - 0.4)
    # greedy's eta is the safe visited state nearest under that metric: the one closest in x
    state = np.array([0.7, 1.3, 0.5, -0.7, 0.3, -0.2, 1.0, 0.0])
    safe = model.safe_visited()
    eta, dist = safe.nearest(state)
    assert dist == pytest.approx(np.min(np.abs(safe.states[:, 0] - state[0])))
    assert abs(eta[0] - state[0]) == pytest.approx(dist)
    # the file's own metric (Manhattan over all 8) picks another target
    raw = SafetyModel.load(GYM_MODEL)
    assert raw.metric == Metric(1.0)
    _, raw_dist = raw.with_regions(safe=model.safe).safe_visited().nearest(state)
    assert raw_dist > dist


def test_weights_and_the_name_reach_d_z(tmp_path):
    box = {'safe_low': '[-0.4, 0.0, -.inf, -.inf, -.inf, -.inf, -.inf, -.inf]',
           'safe_high': '[0.4, 1.0, .inf, .inf, .inf, .inf, .inf, .inf]'}
    state = [0.7, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # x 0.3 and y 0.5 outside Z

    def d_z(**values: object) -> float:
        model = prepare.from_params_file(lander_file(tmp_path, **box, **values)).model
        return model.distance_to_safety(state)

    assert d_z() == pytest.approx(0.8)  # empty weights: the model file's Manhattan, all 8
    assert d_z(metric_weights='[2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]') == pytest.approx(0.6)
    assert d_z(metric_weights='[1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]', metric='euclidean') == \
        pytest.approx(math.hypot(0.3, 0.5))
    assert d_z(metric='chebyshev') == pytest.approx(0.5)
    assert d_z(metric_weights='[1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]') == pytest.approx(0.55)


def test_model_metric_keeps_the_model_when_nothing_is_set():
    raw = SafetyModel.load(GYM_MODEL)
    assert prepare.model_metric(raw) == raw.metric
    assert prepare.prepare_model(raw, (), ()) is raw  # nothing set: the very model


@pytest.mark.parametrize('weights, words', [
    ('[1.0, .nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]', 'finite'),
    ('[1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]', '>= 0'),
    ('[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]', 'one > 0'),
    ('[1.0, .inf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]', 'finite'),
])
def test_a_bad_weight_is_one_config_error_naming_the_parameter(tmp_path, weights, words):
    with pytest.raises(ConfigError) as info:
        prepare.from_params_file(lander_file(tmp_path, metric_weights=weights))
    message = str(info.value)
    assert 'metric_weights' in message and words in message and '\n' not in message
    assert message.startswith(str(tmp_path))  # the file is named, as for every bad value


def test_weights_of_the_wrong_length_are_refused_when_the_model_is_known(tmp_path):
    path = lander_file(tmp_path, metric_weights='[1.0, 0.0, 0.0]')
    supervisor_params.load_params_file(path)  # the values alone are fine ...
    with pytest.raises(ConfigError) as info:  # ... but the lander state has 8
        prepare.from_params_file(path)
    assert str(info.value) == ("metric_weights needs 8 values (one per state value ['x', 'y', "
                               "'vx', 'vy', 'angle', 'angular_velocity', 'leg1', 'leg2']), "
                               'got 3')


def test_an_unknown_metric_name_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"metric must be one of \['model', 'manhattan', "
                                          r"'euclidean', 'chebyshev'\], got 'taxicab'"):
        prepare.from_params_file(lander_file(tmp_path, metric='taxicab'))
    assert supervisor_params.check('metric_weights', [1.0, -2.0]).startswith('metric_weights')
    assert supervisor_params.check('metric_weights', []) == ''
