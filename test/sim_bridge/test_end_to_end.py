"""End to end in one process: bridge, policy and supervisor on one executor, DDS on loopback.

The graph of the demo: sim bridge (lock-step) -> state -> policy -> nominal_cmd -> supervisor
(``trigger: paired``) -> cmd -> sim bridge; a watcher records every topic.
"""
from __future__ import annotations

from selfstab_ros.ros.supervisor_node import SupervisorNode
from sim_bridge.bridge_node import SimBridgeNode
from sim_bridge.lander_recording import record_lander_model
from sim_bridge.policy_node import PolicyNode

STAY = -1
PUSHES = 5


def build(graph, world: str, bridge: dict, supervisor: dict, yaml) -> SimBridgeNode:
    ctx = graph.ros.context
    b = graph.ros.add(SimBridgeNode(context=ctx, parameter_overrides=graph.overrides(
        {'world': world, 'wait_for_subscribers': 3, **bridge})))
    graph.ros.add(PolicyNode(context=ctx, parameter_overrides=graph.overrides(
        {'world': world})))
    graph.ros.add(SupervisorNode(
        context=ctx, cli_args=['--ros-args', '--params-file', str(yaml)],
        parameter_overrides=graph.overrides(
            {'trigger': 'paired', **graph.SUPERVISOR_TIMEOUTS, **supervisor})))
    return b


def test_grid_robot_recovers_from_every_push_in_extent_steps(graph):
    w = graph.watcher()
    build(graph, 'maze', {'perturb_prob': 0.0, 'perturb_max': 5, 'perturb_at_step': 2,
                          'seed': 7}, {}, graph.GRID_YAML)

    def pushed_into_ring():
        return [x for x in w.excursions() if x['extent'] > 0]
    graph.spin_until(lambda: len(pushed_into_ring()) >= PUSHES, what=f'{PUSHES} pushes')
    excursions = pushed_into_ring()
    assert all(x['ended'] == 'recovered' for x in excursions), excursions
    assert all(x['steps'] == x['extent'] for x in excursions), excursions
    ended = [e for e in w.events if e['kind'] == 'ended']
    assert len(ended) >= PUSHES and all(e['steps'] == e['extent'] for e in ended), ended
    rings = [p for p in w.perturbations if p['extent'] > 0]
    assert all(p['legitimate'] for p in w.perturbations)
    assert [x['extent'] for x in excursions] == [p['extent'] for p in rings][:len(excursions)]


def test_pushed_off_the_grid_the_episode_ends_with_the_stop_command(graph):
    w = graph.watcher()
    build(graph, 'maze', {'perturb_prob': 0.0, 'perturb_at_step': 1, 'demand_direction': 0,
                          'demand_cells': 20, 'seed': 3}, {}, graph.GRID_YAML)
    graph.spin_until(lambda: len(w.episodes) >= 3, what='three episodes')
    for episode in w.episodes[:3]:
        assert episode['outcome'] == 'illegitimate' and episode['final_cmd'] == STAY
        assert episode['score'] < -900
    assert any(e['kind'] == 'stop' and 'illegitimate' in e['reason'] for e in w.events)
    assert all(not p['legitimate'] for p in w.perturbations)


def test_lander_pushed_outside_lambda_is_nudged_back(graph):
    model = record_lander_model(10, seed=0).save(graph.tmp_path / 'lander_model.npz')
    w = graph.watcher()
    # A 20 N s shove at step 20 sends the lander beyond |x| = 0.4 in these seeded episodes.
    # nu = 8: with nu = 2 the nudges often crash this lander before it is back (docs/sim.md).
    build(graph, 'lander', {'perturb_prob': 0.0, 'perturb_at_step': 20, 'demand_impulse': 20.0,
                            'seed': 0, 'safe_x': 0.4},
          {'model_path': str(model), 'strategy': 'greedy', 'nudge_period': 8,
           'exit_hysteresis': 3}, graph.LANDER_YAML)

    def recovered():
        return [x for x in w.excursions(perturbed_only=False) if x['recovered']]
    graph.spin_until(lambda: recovered() or len(w.episodes) >= 3, timeout=60.0,
                     what='a lander excursion')
    assert recovered(), w.episodes
    started = [e for e in w.events if e['kind'] == 'started']
    ended = [e for e in w.events if e['kind'] == 'ended']
    assert started and ended and ended[0]['nudges'] > 0
    outside = [s for s in w.states if abs(s[0]) > 0.4]
    assert outside and any(abs(s[0]) <= 0.4 for s in w.states[w.states.index(outside[0]):])
