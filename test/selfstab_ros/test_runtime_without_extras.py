"""The runtime installs alone: nodes and commands with every optional package blocked.

A ``sitecustomize`` on ``PYTHONPATH`` puts a finder first on ``sys.meta_path`` that refuses
pybullet, gymnasium, matplotlib, dask, distributed and tqdm (``ModuleNotFoundError``, as for a
package that is not installed). Under it, real processes over DDS: the supervisor, the fleet
and the recorder; the recorder is killed and ``selfstab reindex`` makes its file whole; then
``selfstab model``, ``learn``, ``check``, ``whatif``, ``replay`` and ``call`` run on what was
recorded, and a progress bar or a default figure is left out rather than failing. The last
checks show the block holds: an import of each package fails, and the commands that need an
extra (the demo, the Dask fan-out, a figure asked for) say which one in a line.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from selfstab_ros.extras import LAZY, PROVIDED_BY

import pytest
import yaml
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.reader import Recording
from selfstab_ros.testing import LockStep, maze_like_model, spin_executor_until, wait_until_active
from selfstab_ros.testing.drives import write_drive_log

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
TIMEOUT = 60.0
BLOCKED = ('pybullet', 'gymnasium', 'matplotlib', 'dask', 'distributed', 'tqdm')
NS = '/bare'

SITECUSTOMIZE = f'''import sys

BLOCKED = {BLOCKED!r}


class Blocked:
    """Finds the blocked packages first, and refuses them as if they were not installed."""

    def find_spec(self, name, path=None, target=None):
        if name.partition('.')[0] in BLOCKED:
            raise ModuleNotFoundError(f'No module named {{name!r}} (blocked)', name=name)
        return None


sys.meta_path.insert(0, Blocked())
'''


@pytest.fixture
def blocked(tmp_path: Path) -> dict[str, str]:
    """The environment entries that block the optional packages in a child process."""
    guard = tmp_path / 'block'
    guard.mkdir()
    (guard / 'sitecustomize.py').write_text(SITECUSTOMIZE)
    path = os.pathsep.join(p for p in (str(guard), os.environ.get('PYTHONPATH', '')) if p)
    return {'PYTHONPATH': path}


def selfstab(blocked: dict[str, str], *args: str | Path, cwd: Path) -> subprocess.CompletedProcess:
    """Run ``python -m selfstab_ros.cli ARGS`` with the optional packages blocked."""
    return subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=TIMEOUT, cwd=cwd,
                          env={**os.environ, **blocked})


def ok(run: subprocess.CompletedProcess, code: int = 0) -> str:
    """Return the output of a run that exited ``code`` with no traceback."""
    assert run.returncode == code and 'Traceback' not in run.stderr, (run.args, run.returncode,
                                                                      run.stdout, run.stderr)
    return run.stdout


def one_line_naming(run: subprocess.CompletedProcess, extra: str) -> str:
    """Return the one line a run that needs ``extra`` printed on stderr; check its exit code."""
    assert run.returncode != 0 and 'Traceback' not in run.stderr, (run.args, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and f"the '{extra}' extra" in lines[0], (run.args, run.stderr)
    return lines[0]


def grid_state(cell: tuple[int, int]) -> Float64MultiArray:
    return Float64MultiArray(data=[float(v) for v in cell])


def drive_supervisor(ros, node: Node) -> int:
    """Drive the supervisor in ``NS`` through a push out of Z and back; return states sent."""
    state_pub = node.create_publisher(Float64MultiArray, f'{NS}/state', 10)
    nominal_pub = node.create_publisher(Int32, f'{NS}/nominal_cmd', 10)
    cmds: list[int] = []
    node.create_subscription(Int32, f'{NS}/cmd', lambda m: cmds.append(m.data), 100)
    # the supervisor and the recorder on both inputs, before a pair is sent
    ros.spin_until(lambda: state_pub.get_subscription_count() >= 2
                   and nominal_pub.get_subscription_count() >= 2
                   and node.count_publishers(f'{NS}/cmd') >= 1, TIMEOUT, 'discovery')
    wait_until_active(node, ros.executor, f'{NS}/supervisor', TIMEOUT)
    lock = LockStep(ros.executor, state_pub, nominal_pub, cmds, timeout=TIMEOUT)
    lock.sync(grid_state((8, 8)), Int32(data=2), 2)  # in Z the nominal passes
    cell, sent = (8, 3), 1
    # pushed to column 3, out of Z: nudged back east (E = 2) one cell a step
    while cell[1] < 6:
        assert lock.send(grid_state(cell), Int32(data=3)) == 2, cell
        cell, sent = (cell[0], cell[1] + 1), sent + 1
    for _ in range(3):  # back in Z: the nominal (W = 3) again
        lock.send(grid_state((9, 9)), Int32(data=3))
        sent += 1
    assert lock.send(grid_state((9, 9)), Int32(data=3)) == 3
    return sent + 1


def ask_fleet_robot(ros, node: Node, ns: str) -> None:
    """Send robot ``ns`` of the fleet a safe state until its supervisor passes the nominal."""
    state_pub = node.create_publisher(Float64MultiArray, f'/{ns}/state', 10)
    nominal_pub = node.create_publisher(Int32, f'/{ns}/nominal_cmd', 10)
    cmds: list[int] = []
    node.create_subscription(Int32, f'/{ns}/cmd', lambda m: cmds.append(m.data), 100)
    ros.spin_until(lambda: state_pub.get_subscription_count() > 0
                   and nominal_pub.get_subscription_count() > 0, TIMEOUT, f'/{ns} discovery')
    wait_until_active(node, ros.executor, f'/{ns}/supervisor', TIMEOUT)
    deadline = time.monotonic() + TIMEOUT
    while 1 not in cmds:  # trigger state: the state is answered with the last nominal (S = 1)
        assert time.monotonic() < deadline, cmds[-10:]
        n = len(cmds)
        nominal_pub.publish(Int32(data=1))
        state_pub.publish(grid_state((9, 9)))
        try:
            spin_executor_until(ros.executor, lambda: len(cmds) > n, 2.0,  # noqa: B023
                                f'a cmd on /{ns}')
        except AssertionError:
            continue  # an answer lost while the robot's graph connects: send again


def on_disk(path: Path) -> dict[str, int]:
    """Messages per topic in the complete chunks of a file that is still being written."""
    try:
        return Recording(path).report.per_topic
    except (RecordingError, OSError):  # not even the header written yet
        return {}


def grid_params(path: Path, model: Path) -> Path:
    """The grid supervisor's params file, paired and with timeouts no loaded host reaches.

    The supervisor runs with it, and the what-if and learning read the same file, so they
    decide as the node did.
    """
    class Quoted(yaml.SafeDumper):
        """Every string single-quoted: rcl's parser reads a bare N as a boolean."""

    Quoted.add_representer(str, lambda dumper, value: dumper.represent_scalar(
        'tag:yaml.org,2002:str', value, style="'"))
    doc = yaml.safe_load((CONFIG / 'supervisor_grid.yaml').read_text())
    doc['/**']['ros__parameters'].update(model_path=str(model), trigger='paired',
                                         state_timeout=10.0, nominal_timeout=10.0, rate_hz=1.0)
    path.write_text(yaml.dump(doc, Dumper=Quoted, sort_keys=False))
    return path


def test_the_nodes_and_the_runtime_commands_run_without_the_extras(ros, node_processes,
                                                                   blocked, tmp_path):
    model = maze_like_model(tmp_path / 'grid.npz')
    empty = maze_like_model(tmp_path / 'empty.npz', learned=False)
    params = grid_params(tmp_path / 'supervisor.yaml', model)
    log = tmp_path / 'run.mcap'
    start = node_processes.start
    supervisor = start('selfstab_ros.ros.supervisor_node', [
        '--params-file', str(params), '-r', f'__ns:={NS}'], 'supervisor', blocked)
    fleet = start('selfstab_ros.ros.fleet', [
        '--params-file', str(CONFIG / 'fleet_grid.yaml'), '-p', f'model_path:={model}'],
        'fleet', blocked)
    recorder = start('selfstab_ros.ros.recorder', [
        '-p', f'output:={log}', '-p', 'flush_interval:=0.1', '-p', 'status_period:=0.0',
        '-r', f'__ns:={NS}'], 'recorder', blocked)
    node = ros.add(Node('bare_robot', context=ros.context))
    states = drive_supervisor(ros, node)
    ask_fleet_robot(ros, node, 'r0')

    # selfstab call against the running supervisor
    who = ['--node', f'{NS}/supervisor', '--timeout', '20']
    assert 'state: active' in ok(selfstab(blocked, 'call', *who, 'lifecycle', 'get',
                                          cwd=tmp_path))
    assert ok(selfstab(blocked, 'call', *who, 'enable', 'true', cwd=tmp_path)).strip() == (
        'enabled = True')

    # the recorder is killed once every state and its answer is in a written chunk: reindex
    # makes the file whole
    deadline = time.monotonic() + TIMEOUT
    while not (on_disk(log).get(f'{NS}/state', 0) == states
               and on_disk(log).get(f'{NS}/cmd', 0) >= states):
        assert time.monotonic() < deadline and recorder.poll() is None, node_processes.logs()
        ros.executor.spin_once(timeout_sec=0.1)
    recorder.kill()
    recorder.wait(timeout=TIMEOUT)
    assert not Recording(log).report.complete
    ok(selfstab(blocked, 'reindex', log, cwd=tmp_path))
    assert Recording(log).report.complete
    assert Recording(log).report.per_topic[f'{NS}/cmd'] >= states
    codes = dict(zip(('supervisor', 'fleet'), (node_processes.stop(supervisor),
                                                  node_processes.stop(fleet))))
    assert codes == {'supervisor': 0, 'fleet': 0}, node_processes.logs()
    assert 'Traceback' not in node_processes.logs(), node_processes.logs()

    topics = ['--state-topic', f'{NS}/state', '--nominal-topic', f'{NS}/nominal_cmd',
              '--cmd-topic', f'{NS}/cmd']
    # replay: what the file holds, the what-if (no figure unless asked), republish
    info = ok(selfstab(blocked, 'replay', log, '--info', cwd=tmp_path))
    line = next(x for x in info.splitlines() if f'Topic: {NS}/state |' in x)
    assert f'| Count: {states} |' in line, line
    run = selfstab(blocked, 'replay', log, '--what-if', model, '--params-file', params,
                   *topics, '--events-topic', f'{NS}/supervisor_events', cwd=tmp_path)
    assert f'{states} states' in ok(run) and not run.stderr.strip(), run.stderr
    assert not list(tmp_path.glob('*.png'))
    assert 'published' in ok(selfstab(blocked, 'replay', log, '--rate', '20', '--topics',
                                      f'{NS}/state', cwd=tmp_path))
    # whatif over the log. (What it would have done depends on the order in which the
    # recorder received the topics, which a loaded host may shuffle beyond the what-if's
    # order window; test_whatif_agreement.py holds it to the node. Here: it runs.)
    summary = json.loads(ok(selfstab(blocked, 'whatif', log, '--model', model,
                                     '--params-file', params, *topics, '--json',
                                     cwd=tmp_path)))
    assert summary['totals']['states'] == states and len(summary['logs']) == 1
    # learn (its progress bar left out: nothing on stderr), model info and merge, check;
    # exit 1 is "nothing learned", which the order of the recording may also decide
    run = selfstab(blocked, 'learn', log, '--params-file', params, '--model', empty,
                   '--state-topic', f'{NS}/state', '--nominal-topic', f'{NS}/cmd',
                   '-o', tmp_path / 'learned.npz', cwd=tmp_path)
    assert run.returncode in (0, 1) and 'Traceback' not in run.stderr, run.stderr
    assert 'control steps' in run.stdout and run.stderr == '', (run.stdout, run.stderr)
    assert '|Psi|' in ok(selfstab(blocked, 'model', 'info', tmp_path / 'learned.npz',
                                  cwd=tmp_path))
    ok(selfstab(blocked, 'model', 'merge', model, tmp_path / 'learned.npz', '-o',
                tmp_path / 'merged.npz', cwd=tmp_path))
    assert 'HOLDS' in ok(selfstab(blocked, 'check', tmp_path / 'merged.npz', '--layout', 'open',
                                  cwd=tmp_path))
    # the onboarding path: model init from a spec, learn a drive log, the continuous check
    drive = write_drive_log(tmp_path / 'drive.mcap', steps=200)
    holonomic = CONFIG / 'supervisor_holonomic.yaml'
    ok(selfstab(blocked, 'model', 'init', CONFIG / 'holonomic_spec.yaml', '-o',
                tmp_path / 'holo_empty.npz', cwd=tmp_path))
    run = selfstab(blocked, 'learn', drive, '--params-file', holonomic, '--model',
                   tmp_path / 'holo_empty.npz', '--state-topic', '/odom', '--nominal-topic',
                   '/cmd_vel_policy', '-o', tmp_path / 'holo.npz', cwd=tmp_path)
    assert 'learned 199 transitions' in ok(run) and run.stderr == ''  # a seeded drive
    run = selfstab(blocked, 'check', tmp_path / 'holo.npz', '--params-file', holonomic,
                   '--samples', '30', cwd=tmp_path)
    assert run.returncode in (0, 1) and 'recoverability condition' in run.stdout, run.stderr


def test_the_block_holds_and_a_missing_extra_is_named_in_one_line(blocked, tmp_path):
    code = (f'import importlib\nfor name in {BLOCKED!r}:\n    try:\n'
            '        importlib.import_module(name)\n    except ModuleNotFoundError:\n'
            '        continue\n    print(name)\n')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=TIMEOUT, env={**os.environ, **blocked})
    assert run.returncode == 0 and run.stdout == '', run.stdout + run.stderr
    # the same code without the block imports every one (make test installs every extra)
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=TIMEOUT)
    assert run.stdout.split() == list(BLOCKED), run.stderr
    assert set(BLOCKED) <= set(PROVIDED_BY) and set(LAZY) == set(BLOCKED)
    # a command made of an extra says which one
    assert 'sim' in one_line_naming(selfstab(blocked, 'bench', 'sim', cwd=tmp_path), 'sim')
    model = maze_like_model(tmp_path / 'grid.npz')
    log = tmp_path / 'run.mcap'
    from selfstab_ros.testing.synthetic import write_grid_run
    write_grid_run(log, seconds=2.0)
    one_line_naming(selfstab(blocked, 'whatif', log, '--model', model, '--workers', '2',
                             cwd=tmp_path), 'dask')
    # a figure asked for by name is refused naming its extra; the default one is skipped
    one_line_naming(selfstab(blocked, 'replay', log, '--what-if', model, '--png',
                             tmp_path / 'timeline.png', cwd=tmp_path), 'plots')
