from sim_bridge import demo, graph
from sim_bridge.demo import lander_comparison


def test_demo_prints_the_strategies_on_the_twin_of_the_deployed_graph(table):
    text = lander_comparison(1, 0, graph.lander_model())
    assert 'the twin of the deployed graph' in text and 'the node runs shield' in text
    rows = table(text)
    assert [r[3] for r in rows[1:]] == ['rl-only', 'greedy', 'plan', 'plan-mi', 'shield']
    assert {r[2] for r in rows[1:]} == {'heuristic/lander_bullet_safety'}


def test_the_demo_supervises_the_lander_with_the_shipped_model_and_the_shield():
    sup = graph.supervisor_settings('lander')
    assert sup['strategy'] == 'shield' and sup['nudge_period'] == 1
    assert sup['shield']['fault_response'] == 'hands_off'
    assert graph.lander_model() == graph.config_dir() / 'models' / 'lander_bullet_safety.npz'
    assert graph.LANDER_STRATEGY == 'shield'
    assert demo.parser().get_default('domain_id') is None


def test_twin_check_says_whether_the_received_reports_are_the_twins():
    from sim_bridge import twin

    run = graph.Run('lander', 'lander_ss', True, 1)
    setting = graph.node_parameters(run, seed=0, layout='open',
                                    model=graph.lander_model()).with_bridge(max_steps=80)
    mine = twin.run(setting)
    # what the demo's watcher would have received: the reports with seq and stamp
    run.results = [{'seq': 0, 'stamp': 1.6, **r} for r in mine.episodes]
    run.perturbations = [{'seq': i, 'stamp': 0.0, **p} for i, p in enumerate(mine.perturbations)]
    run.events = [{'seq': i, 'stamp': 0.0, **e} for i, e in enumerate(mine.events)]
    assert 'lander RL + SS: identical to the twin' in demo.twin_check([run], {'lander_ss':
                                                                             setting})
    run.results[0]['score'] += 0.5
    assert 'DIFFERENT from the twin: episode 0: score' in demo.twin_check(
        [run], {'lander_ss': setting})
