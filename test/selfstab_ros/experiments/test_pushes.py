import numpy as np

from selfstab_ros.cli.experiment_pushes import main
from selfstab_ros.core import SafetyModel, StabilizerConfig
from selfstab_ros.experiments.lander import metric_for, models_dir, safe_region
from selfstab_ros.experiments.pushes import detection, record_store
from selfstab_ros.learning.lander_envs import Gust, heuristic_policy, make_env


def test_gusts_mid_recovery_are_detected_on_the_lander(capsys):
    env = make_env('gym')
    policy = heuristic_policy(env)
    base = SafetyModel.load(models_dir() / 'lander_gym_safety.npz')
    model = base.with_regions(safe=safe_region(0.2, base.legitimate),
                              metric=metric_for('x', base))
    model.transitions = record_store(env, policy, range(10_000, 10_010),
                                     np.random.default_rng(0))
    config = StabilizerConfig(strategy='lookahead', nudge_period=10, exit_hysteresis=3)
    pushed = detection(env, policy, model, Gust(0.05, 0.2, 0.5), range(4), config)
    assert pushed['gusts'] >= 3 and pushed['detected'] >= pushed['gusts'] - 1
    quiet = detection(env, policy, model, Gust(0.0), range(4), config)
    assert quiet['gusts'] == 0 and quiet['false_alarms'] <= 0.01 * quiet['recovering_steps']
    assert main(['--episodes', '1', '--record-episodes', '2']) == 0
    assert '| x |' in capsys.readouterr().out
