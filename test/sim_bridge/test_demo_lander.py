from sim_bridge import demo
from sim_bridge.demo import lander_comparison


def test_demo_prints_the_strategies_on_the_twin_of_the_deployed_graph(table):
    text = lander_comparison(1, 0, demo.lander_model_path(None))
    assert 'the twin of the deployed graph' in text and 'the node runs plan' in text
    rows = table(text)
    assert [r[3] for r in rows[1:]] == ['rl-only', 'greedy', 'plan', 'plan-mi']
    assert {r[2] for r in rows[1:]} == {'heuristic/lander_bullet_safety'}


def test_the_demo_supervises_the_lander_with_the_shipped_model_and_plan_mi():
    sup = demo.supervisor_settings('lander')
    assert sup['strategy'] == 'plan' and sup['plan.nominal_margin'] == 0.2
    assert demo.lander_model_path(None) == demo.CONFIG / 'models' / 'lander_bullet_safety.npz'
