import shutil

import numpy as np

from selfstab_ros.cli import train_lander_transitions
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.experiments.lander import models_dir


def test_recorded_transitions_join_the_model_and_omega_psi_stay(tmp_path, capsys):
    shutil.copy(models_dir() / 'lander_gym_safety.npz', tmp_path)
    before = SafetyModel.load(tmp_path / 'lander_gym_safety.npz')
    assert train_lander_transitions.main(['--envs', 'gym', '--episodes', '3', '--capacity', '150',
                                          '--models-dir', str(tmp_path)]) == 0
    after = SafetyModel.load(tmp_path / 'lander_gym_safety.npz')
    store = after.transitions
    assert len(store) == 150 and store.seen > 150
    np.testing.assert_array_equal(after.omega.counts, before.omega.counts)
    np.testing.assert_array_equal(np.asarray(after.visited.states),
                                  np.asarray(before.visited.states))
    assert after.actions == before.actions and after.safe == before.safe
    assert '150 transitions kept' in capsys.readouterr().out
    assert train_lander_transitions.main(['--envs', 'moon', '--models-dir', str(tmp_path)]) == 2
