"""The stuck-engine scenario: the engine fires nothing in its stretch, detection is recorded,
the oracle cells switch the shield off knowing the fault, and the table is the run's."""
import csv

import numpy as np

from selfstab_ros.cli import experiment_lander_eval
from selfstab_ros.experiments import lander_fault as lf
from selfstab_ros.learning.lander_envs import ACTIONS, make_env


class Recorder:
    """An env stand-in that records what it is stepped with."""

    def __init__(self):
        self.unwrapped = self
        self.observation_space = None
        self.played = []

    def reset(self, *, seed, **kwargs):
        return np.zeros(8), {}

    def step(self, action):
        self.played.append(action)
        return np.zeros(8), 0.0, False, False, {}


class Switch:
    """An arbiter stand-in: what set_enabled was last told."""

    enabled = True

    def set_enabled(self, on):
        self.enabled = on


def test_the_dead_engine_fires_nothing_only_in_its_stretch_and_the_other_always():
    env = Recorder()
    fault = lf.FaultScenario(start=2, length=3)
    wrapped = lf.StuckEngine(env, fault)
    wrapped.reset(seed=0)  # even seed: the left engine
    left, right = ACTIONS.index('left'), ACTIONS.index('right')
    for _ in range(7):
        wrapped.step(left)
    wrapped.step(right)
    idle = ACTIONS.index('noop')
    assert env.played == [left, left, idle, idle, idle, left, left, right]
    assert wrapped.record.uses == [2, 3, 4] and wrapped.record.engine == left


def test_the_oracles_switch_the_arbiter_off_at_the_onset_or_the_first_dead_use():
    fault = lf.FaultScenario(start=2, length=4)
    left, main = ACTIONS.index('left'), ACTIONS.index('main')
    for when, off_after in (('onset', 2), ('first_use', 4)):
        switch = Switch()
        wrapped = lf.StuckEngine(Recorder(), fault, oracle=(when, switch))
        wrapped.reset(seed=0)
        states = []
        for a in [main, main, main, main, left, main, main, main]:
            wrapped.step(a)
            states.append(switch.enabled)
        # off from the step that meets the condition until the stretch ends at step 6
        assert states == [t < off_after or t >= 6 for t in range(8)], when


def test_a_quick_fault_run_prints_detection_and_the_oracle_cells(tmp_path, capsys):
    out = tmp_path / 'fault'
    assert experiment_lander_eval.main([
        '--fault', '--envs', 'gym', '--policies', 'heuristic', '--episodes', '2',
        '--strategies', 'shield', 'shield-off-at-onset', '--out', str(out),
        '--no-progress']) == 0
    text = capsys.readouterr().out
    assert '| gym | shoves | heuristic | shield-off-at-onset |' in text
    assert 'fires nothing for steps 30..329' in text
    rows = {r['strategy']: r for r in csv.DictReader(open(out / 'lander_eval_fault.csv',
                                                          encoding='utf-8'))}
    assert set(rows) == {'rl-only', 'shield', 'shield-off-at-onset'}
    assert int(rows['shield']['fault_used']) >= int(rows['shield']['fault_detected'])
    assert experiment_lander_eval.main(['--envs', 'gym', '--strategies',
                                        'shield-off-at-onset', '--out', str(tmp_path)]) == 2
    assert 'unknown strategy' in capsys.readouterr().err


def test_the_gym_lander_under_a_dead_engine_is_the_same_episode_for_rl_only():
    """Nothing but the fault changes: two RL-only plays of one seed are identical."""
    from selfstab_ros.experiments import lander_eval as le
    env = make_env('gym')
    model = le.lander_model(env, 'gym', 0.2)
    policy = le.load_policy(env, 'gym', 'heuristic')
    wrapped = lf.StuckEngine(env, lf.FaultScenario())
    a = le.play(wrapped, policy, None, le.SCENARIOS['shoves'], 30001, model)
    b = le.play(wrapped, policy, None, le.SCENARIOS['shoves'], 30001, model)
    assert a['score'] == b['score'] and a['steps'] == b['steps']
    assert wrapped.record.uses and all(30 <= u < 330 for u in wrapped.record.uses)
