"""The deployed lander graph over DDS and its in-process twin agree, step by step."""
import copy

from sim_bridge import graph, parity, twin


def _short(model, episodes=3, max_steps=120):
    """The demo's lander settings (supervised and RL-only), shortened for a test."""
    return parity.settings_for(episodes, 'deployed', model, max_steps=max_steps)


def test_the_twin_plays_what_the_graph_over_dds_plays(tmp_path):
    # The graph as the demo starts it: bridge, policy, supervisor processes on loopback DDS.
    model = graph.lander_model()
    settings = _short(model)
    diffs, dds, twins = parity.check(settings, logs=tmp_path, timeout=120.0)
    assert diffs == {'lander_ss': [], 'lander_rl': [], 'dds': []}, diffs
    ss, rl = twins['lander_ss'], twins['lander_rl']
    assert len(ss.episodes) == 3 and len(ss.states) == len(ss.cmds) == len(dds['lander_ss'].cmds)
    # Not a vacuous match: the supervisor nudged, so its commands are not the policy's.
    assert sum(c['nudges'] for c in ss.counts) > 0
    assert any(e['kind'] == 'started' for e in dds['lander_ss'].events)
    assert ss.cmds != rl.cmds[:len(ss.cmds)]


def test_compare_names_the_first_step_where_runs_differ(tmp_path):
    model = graph.lander_model()
    run = twin.run(_short(model, episodes=1, max_steps=60)['lander_ss'], record_steps=True)
    assert parity.compare(run, copy.deepcopy(run)) == []
    other = copy.deepcopy(run)
    other.cmds[17] = (other.cmds[17] + 1) % 4
    other.episodes[0]['score'] += 1.0
    diffs = parity.compare(other, run)
    assert any('commands differ first at step 17' in d for d in diffs), diffs
    assert any(d.startswith('episode 0: score') for d in diffs), diffs


def test_the_twin_is_deterministic_and_follows_its_parameters(tmp_path):
    model = graph.lander_model()
    setting = _short(model, episodes=2, max_steps=100)['lander_ss']
    a = twin.run(setting, record_steps=True)
    assert parity.compare(a, twin.run(setting, record_steps=True)) == []
    plan = twin.run(setting.with_supervisor(**parity.STRATEGIES['plan']), record_steps=True)
    assert parity.compare(a, plan)  # another strategy: another run


def test_align_pairs_each_state_with_the_command_after_it():
    states = [(10, [0.0]), (20, [1.0]), (30, [2.0])]
    # a watchdog stop before the first state answers nothing; state 1 got two commands
    cmds = [(5, 0), (12, 1), (21, 2), (22, 3), (31, 1), (40, 0)]
    got_states, got_cmds, problems = parity.align(states, cmds)
    assert got_states == [[0.0], [1.0], [2.0]]
    assert got_cmds == [1, 2, 1]
    assert problems == ['state 1 answered by 2 commands [2, 3]']
    assert parity.align(states, [(12, 1)])[2] == ['state 1 answered by no command',
                                                  'state 2 answered by no command']


def test_the_twin_loads_no_rclpy():
    import subprocess
    import sys
    from pathlib import Path

    code = ('import sys, sim_bridge.twin, sim_bridge.twin_eval; '
            'sys.exit(int(any(m.split(".")[0] == "rclpy" for m in sys.modules)))')
    root = Path(__file__).resolve().parents[2]
    assert subprocess.run([sys.executable, '-c', code], cwd=root, timeout=60).returncode == 0
