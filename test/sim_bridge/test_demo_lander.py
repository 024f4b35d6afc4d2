from sim_bridge.demo import lander_comparison


def test_demo_prints_the_five_lander_strategies_side_by_side():
    text = lander_comparison(1, 0)
    assert 'same seeds and shoves' in text
    for strategy in ('rl-only', 'greedy', 'lookahead', 'plan', 'plan-mi', 'plan-pm'):
        assert f'| bullet | shoves | heuristic | {strategy} |' in text
