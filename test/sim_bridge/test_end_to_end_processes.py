"""End to end across processes: bridge, policy and supervisor each in their own process.

Started as ``ros2 run`` would (``python -m <module> --ros-args ...``) with the shipped parameter
file; this process only watches the topics and, at the end, changes bridge parameters at run
time and calls ``~/perturb`` to push the robot off the grid.
"""
from __future__ import annotations

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger

STAY = -1
PUSHES = 4


def int_param(name: str, value: int) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                        integer_value=value))


def call(graph, client, request, *, retry=True):
    # a process's answer can be lost right after discovery: await_answer asks again (retry)
    import time

    from selfstab_ros.ros.call import await_answer
    graph.spin_until(client.service_is_ready, what=f'{client.srv_name} ready')
    answer = await_answer(client, request, lambda: graph.ros.executor.spin_once(timeout_sec=0.05),
                          time.monotonic() + 60.0, retry=retry)
    assert answer is not None, f'{client.srv_name} did not answer'
    return answer


def test_grid_robot_graph_in_separate_processes(graph):
    w = graph.watcher()
    timeouts = [f'{k}:={v}' for k, v in graph.SUPERVISOR_TIMEOUTS.items()]
    graph.start('sim_bridge.bridge_node', [
        '-p', 'world:=maze', '-p', 'perturb_prob:=0.0', '-p', 'perturb_max:=5',
        '-p', 'perturb_at_step:=2', '-p', 'seed:=11', '-p', 'wait_for_subscribers:=3'],
        'bridge')
    graph.start('sim_bridge.policy_node', ['-p', 'world:=maze'], 'policy')
    graph.start('selfstab_ros.ros.supervisor_node', [
        '--params-file', str(graph.GRID_YAML), '-p', 'trigger:=paired',
        *[a for t in timeouts for a in ('-p', t)]], 'supervisor')

    def ring():
        return [x for x in w.excursions() if x['extent'] > 0]
    try:
        graph.spin_until(lambda: len(ring()) >= PUSHES, timeout=60.0, what=f'{PUSHES} pushes')
    except AssertionError:
        raise AssertionError(graph.logs()) from None
    assert all(x['ended'] == 'recovered' and x['steps'] == x['extent'] for x in ring()), ring()
    seqs = [e['seq'] for e in w.episodes]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))

    # Now push it off the grid on demand: north, 20 cells.
    node = w.node
    setter = node.create_client(SetParameters, 'sim_bridge/set_parameters')
    reply = call(graph, setter, SetParameters.Request(parameters=[
        int_param('demand_direction', 0), int_param('demand_cells', 20),
        int_param('perturb_at_step', 0)]))
    assert all(r.successful for r in reply.results)
    done = len(w.episodes)
    perturb = node.create_client(Trigger, 'sim_bridge/perturb')
    assert call(graph, perturb, Trigger.Request(), retry=False).success  # a push: once
    graph.spin_until(lambda: any(e['outcome'] == 'illegitimate' for e in w.episodes[done:]),
                     timeout=60.0, what='the episode pushed off the grid')
    off = next(e for e in w.episodes[done:] if e['outcome'] == 'illegitimate')
    assert off['final_cmd'] == STAY
    procs = list(graph.procs)
    codes = graph.stop_processes()
    assert codes == [0, 0, 0], (codes, '\n'.join(
        f'--- {p.log.name}\n' + p.log.read_text(errors='replace')[-3000:] for p in procs))
