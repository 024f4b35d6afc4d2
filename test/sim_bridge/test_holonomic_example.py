"""The onboarding example end to end: spec -> drive log -> learn -> check -> deploy -> what-if."""
from sim_bridge.holonomic_example import run_example


def test_worked_example_from_spec_to_deployment(tmp_path):
    f = run_example(tmp_path, drive_steps=300, deploy_steps=600, seed=1)
    assert f['drive']['dropped'] == 0 and f['learn_exit'] == 0
    assert f['check']['holds'] and f['check']['share'] == 1.0
    sup, unsup = f['supervised'], f['unsupervised']
    assert sup['shoves']['shoves'] == unsup['shoves']['shoves'] == 10  # one every 60 steps
    # every shove out of Z is nudged back; without the supervisor most are not
    assert sup['shoves']['out_of_z'] >= 5
    assert sup['shoves']['recovered'] == sup['shoves']['out_of_z']
    assert sup['shoves']['left_yard'] == 0
    assert sup['recoveries']['ended'] == sup['recoveries']['started'] >= 5
    assert unsup['shoves']['recovered'] < unsup['shoves']['out_of_z']
    # the what-if on the deploy log replays the same recoveries
    # the node's own rule from the same params file: the recorded commands reproduced (100%
    # measured; a stall near a 0.5 s timeout on a loaded machine may cost one or two, since the
    # what-if judges staleness on the recorder's log times)
    w = f['whatif']
    assert abs(w['recoveries']['started'] - sup['recoveries']['started']) <= 1
    assert abs(w['recoveries']['ended'] - sup['recoveries']['ended']) <= 1
    assert w['recorded_commands_reproduced'] >= 0.98 * w['recorded_commands'] > 0
