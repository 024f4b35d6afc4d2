"""The plan strategy's parameters (``plan.*``) from a params file, pure (no ROS)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.strategies.plan import PlanStrategy
from selfstab_ros.experiments.lander_eval import LANDER_PLANNER
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare

ROOT = Path(__file__).resolve().parents[3]
LANDER_YAML = ROOT / 'config' / 'supervisor_lander.yaml'

# LANDER_PLANNER as parameters; the terms by name and by index (angle is attribute 4)
LANDER_PLAN = """
    strategy: plan
    nudge_period: 4
    exit_hysteresis: 1
    plan:
      horizon: 3
      hold: 4
      neighbors: 32
      path_weight: 0.5
      safety: ['4:-0.4:0.4:5', 'vy:-0.6:inf:5', 'x:-0.9:0.9:50', 'y:-inf:1.2:10']
"""


def params_file(tmp_path: Path, extra: str) -> Path:
    """Return the shipped lander params file with ``extra`` keys replacing its own."""
    keys = {line.split(':')[0].strip() for line in extra.splitlines()
            if line.startswith('    ') and not line.startswith('     ')}
    lines = [line for line in LANDER_YAML.read_text().splitlines()
             if line.split(':')[0].strip() not in keys or not line.startswith('    ')
             or line.startswith('     ')]
    path = tmp_path / 'supervisor.yaml'
    path.write_text('\n'.join(lines) + '\n' + extra.strip('\n') + '\n')
    return path


def test_a_params_file_builds_the_lander_planner(tmp_path):
    sup = prepare.from_params_file(params_file(tmp_path, LANDER_PLAN))
    stabilizer = sup.new_stabilizer()
    assert isinstance(stabilizer.strategy, PlanStrategy)
    assert stabilizer.strategy.config == LANDER_PLANNER
    assert stabilizer.config.nudge_period == 4 == stabilizer.strategy.config.hold
    # the offline tools build their arbiter from the same supervision: the same planner
    strategy = sup.new_arbiter().stabilizer.strategy
    assert isinstance(strategy, PlanStrategy) and strategy.config == LANDER_PLANNER


def test_every_plan_key_reaches_the_planner(tmp_path):
    extra = LANDER_PLAN + """      radius: 2.5
      min_neighbors: 4
      ridge: 0.1
      fit: mean
      eps: 0.2
      trim: 3.0
      illegitimate_penalty: 500.0
      between: behaviour
      tail: 6
      rebuild_growth: 1.5
      nominal_margin: 0.2
      nominal_rollout: behaviour
      refit_depth: 1
      policy_k: 7
      policy_capacity: 5000
      policy_rebuild: 250
      nominal_progress: true
"""
    config = prepare.from_params_file(params_file(tmp_path, extra)).new_stabilizer() \
        .strategy.config
    assert config == dataclasses.replace(
        LANDER_PLANNER, radius=2.5, min_neighbors=4, ridge=0.1, fit='mean', eps=0.2, trim=3.0,
        illegitimate_penalty=500.0, between='behaviour', tail=6, rebuild_growth=1.5,
        nominal_margin=0.2, nominal_rollout='behaviour', refit_depth=1, policy_k=7,
        policy_capacity=5000, policy_rebuild=250, nominal_progress=True)


def test_the_defaults_are_the_planners_and_the_params_round_trip():
    p = supervisor_params.params_from_values({'strategy': 'plan'})
    from selfstab_ros.core.model import SafetyModel
    model = SafetyModel.load(ROOT / 'config' / 'models' / 'lander_gym_safety.npz')
    assert prepare.planner_config(p, model) == PlanStrategy(model).config
    changed = p.replace({'plan.horizon': 2, 'plan.safety': ['angle:-1:1:2']})
    assert (changed.plan.horizon, changed.plan.safety) == (2, ('angle:-1:1:2',))
    assert changed.replace({}) == changed


@pytest.mark.parametrize('entry, words', [
    ('vy:-0.6', 'is not attribute:low:high:weight'),
    ('angle:low:0.4:5', 'is not attribute:low:high:weight'),
    ('angle:0.4:-0.4:5', 'low <= high'),
    ('angle:-0.4:0.4:-1', 'weight'),
    ('tilt:-0.4:0.4:5', "attribute 'tilt' is neither one of"),
    ('8:-0.4:0.4:5', 'nor an index 0..7'),
])
def test_a_bad_safety_term_is_a_one_line_config_error_naming_the_key(tmp_path, entry, words):
    path = params_file(tmp_path, LANDER_PLAN.replace("'vy:-0.6:inf:5'", repr(entry)))
    with pytest.raises(ConfigError) as info:
        prepare.from_params_file(path)
    message = str(info.value)
    assert 'plan.safety' in message and words in message and entry in message
    assert '\n' not in message


def test_other_bad_plan_values_name_their_key(tmp_path):
    for extra, key in (('      neighbors: 4\n      min_neighbors: 8\n', 'plan.min_neighbors'),
                       ('      horizon: 0\n', 'plan.horizon'),
                       ('      fit: cubic\n', 'plan.fit'),
                       ('      safety: angle\n', 'plan.safety')):
        plan = LANDER_PLAN.replace('      horizon: 3\n', '') if 'horizon' in extra \
            else LANDER_PLAN
        plan = plan.replace("      safety: ['4", "      safety_: ['4") if 'safety' in extra \
            else plan
        with pytest.raises(ConfigError, match=key.replace('.', r'\.')):
            prepare.from_params_file(params_file(tmp_path, plan + extra))
    assert 'plan.safety' in supervisor_params.check('plan.safety', ['x:0'])
    assert supervisor_params.check('plan.safety', ['x:0:1:1']) == ''


def test_the_lander_yaml_block_uncommented_builds_the_lander_planner(tmp_path):
    lines = LANDER_YAML.read_text().splitlines()
    start = lines.index('    # strategy: plan')
    end = next(i for i in range(start, len(lines)) if lines[i].startswith('    #   safety:'))
    block = [line.replace('    # ', '    ', 1) for line in lines[start:end + 1]]
    active = [line for line in lines[:start] + lines[end + 1:]
              if line.split(':')[0].strip() not in ('strategy', 'nudge_period',
                                                    'exit_hysteresis')]
    path = tmp_path / 'lander_plan.yaml'
    path.write_text('\n'.join(active + block) + '\n')
    stabilizer = prepare.from_params_file(path).new_stabilizer()
    assert stabilizer.config.strategy == 'plan'
    assert stabilizer.strategy.config == LANDER_PLANNER
    assert stabilizer.config.nudge_period == LANDER_PLANNER.hold
