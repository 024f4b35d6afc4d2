"""A bounded smoke test of ``selfstab demo``: the real command, checked against its own data.

The smallest run that still exercises every piece over DDS: the maze graph (sim bridge, policy,
supervisor, recorder, each in its own process) for three episodes per run, no lander. The MCAP it
writes is decoded with the independent ``mcap`` / ``mcap_ros2`` reader (not the package's own),
and the summary table the demo prints is recomputed from the recorded messages. Seed 0 is a run
with one push into the unsafe ring, so the supervisor runs one recovery of one nudge.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from sim_bridge.demo_summary import STARTUP_STOP_REASONS

ROOT = Path(__file__).resolve().parents[2]
EPISODES = 3
NS = '/maze_ss'
TOPICS = {f'{NS}/{t}' for t in ('state', 'nominal_cmd', 'cmd', 'episodes', 'perturbations',
                                 'supervisor_events', 'supervisor/config')} | {'/diagnostics'}
STOP = -1


def table_rows(text: str, world: str) -> dict[str, tuple[str, str]]:
    """Return the rows of one world's summary table: name -> (RL + SS cell, RL only cell)."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f'== {world}:'))
    rows: dict[str, tuple[str, str]] = {}
    for line in lines[start + 2:]:
        if not line.strip() or line.startswith('maze RL'):
            break
        if len(line) > 34 and line[34:].strip():
            rows[line[:34].strip()] = (line[34:65].strip(), line[65:].strip())
    return rows


def read_mcap(path: Path) -> tuple[dict[str, list], dict[str, list[int]], int]:
    """Decode every message; return per topic the decoded messages and their log times."""
    msgs: dict[str, list] = {}
    times: dict[str, list[int]] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stats = reader.get_summary().statistics
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            msgs.setdefault(channel.topic, []).append(decoded)
            times.setdefault(channel.topic, []).append(message.log_time)
    return msgs, times, stats.message_count


@pytest.fixture(scope='module')
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo')
    # No --domain-id: the demo runs in the caller's ROS_DOMAIN_ID (test/conftest.py: this test
    # run's), where ros2 topic echo in another terminal would see it.
    proc = subprocess.run(
        [sys.executable, '-m', 'selfstab_ros.cli', 'demo', '--episodes', str(EPISODES),
         '--lander-episodes', '0', '--seed', '0', '--out', str(out), '--timeout', '90'],
        cwd=ROOT, capture_output=True, text=True, timeout=150)
    logs = '\n'.join(f'--- {p.name}\n{p.read_text(errors="replace")[-2000:]}'
                     for p in sorted(out.glob('*.log')))
    assert proc.returncode == 0, proc.stdout + proc.stderr + logs
    return proc.stdout, out / 'demo_maze_open_ss.mcap'


def test_demo_finishes_with_every_node_stopping_cleanly(demo):
    text, _ = demo
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in text
    assert f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]};' in text
    assert 'demo finished in' in text, text
    assert 'exited with codes' not in text and 'exited early' not in text, text
    rows = table_rows(text, 'maze')
    assert rows['episodes'] == (str(EPISODES), str(EPISODES))


def test_the_recording_decodes_with_the_independent_reader_and_matches_the_printed_counts(demo):
    text, path = demo
    msgs, _, message_count = read_mcap(path)
    assert set(msgs) == TOPICS
    counts = {t: len(m) for t, m in msgs.items()}
    assert sum(counts.values()) == message_count
    line = next(x for x in text.splitlines() if x.startswith('recorded '))
    listed = dict(item.rsplit(' ', 1) for item in line.split('(complete): ', 1)[1].split(', '))
    assert {t: int(n) for t, n in listed.items()} == counts
    assert line.startswith(f'recorded {message_count} messages to {path} (complete)')


def test_the_recorded_graph_is_lock_step(demo):
    text, path = demo
    msgs, _, _ = read_mcap(path)
    episodes = [json.loads(m.data) for m in msgs[f'{NS}/episodes']]
    states = msgs[f'{NS}/state']
    nominal = [m.data for m in msgs[f'{NS}/nominal_cmd']]
    cmds = [m.data for m in msgs[f'{NS}/cmd']]
    assert [e['episode'] for e in episodes] == list(range(EPISODES))
    # One state at each reset and one after each step; the policy answers every state.
    assert len(states) == sum(e['steps'] + 1 for e in episodes)
    assert len(nominal) == len(states)
    # Before the first state the supervisor's timer publishes the stop command; after it, exactly
    # one command per state (seed 0 never leaves L, so none of those is the stop command).
    first = next(i for i, c in enumerate(cmds) if c != STOP)
    assert set(cmds[:first]) <= {STOP}
    answers = cmds[first:]
    assert len(answers) == len(states) and STOP not in answers
    ended = [json.loads(m.data) for m in msgs[f'{NS}/supervisor_events']]
    nudges = sum(int(e['nudges'] or 0) for e in ended if e['kind'] == 'ended')
    # Every command that differs from the policy's is one of the supervisor's nudges (seed 0's
    # nudge happens to be the policy's own choice, so there may be none).
    assert nudges >= 1 and sum(a != n for a, n in zip(answers, nominal)) <= nudges
    assert f'maze RL + SS: {len(states)} states in' in text


def test_the_summary_table_agrees_with_the_recorded_data(demo):
    text, path = demo
    msgs, times, _ = read_mcap(path)
    episodes = [json.loads(m.data) for m in msgs[f'{NS}/episodes']]
    pushes = [json.loads(m.data) for m in msgs[f'{NS}/perturbations']]
    events = [json.loads(m.data) for m in msgs[f'{NS}/supervisor_events']]
    rows = {name: ss for name, (ss, _rl) in table_rows(text, 'maze').items()}

    scores = [e['score'] for e in episodes]
    assert rows['score mean +- std [min, max]'] == (
        f'{statistics.fmean(scores):.1f} +- {statistics.pstdev(scores):.1f} '
        f'[{min(scores):.0f}, {max(scores):.0f}]')
    for outcome, n in Counter(e['outcome'] for e in episodes).items():
        assert rows[f'outcome {outcome}'] == str(n)
    assert rows['perturbations'] == str(len(pushes))
    ring = [p for p in pushes if p['legitimate'] and p['extent'] > 0]
    assert rows['into the unsafe ring'] == str(len(ring)) and ring
    assert rows['off the grid'] == str(sum(not p['legitimate'] for p in pushes))

    pushed = [x for e in episodes for x in e['excursions'] if x['perturbed'] and x['extent'] > 0]
    judged = [x for x in pushed if x['ended'] != 'superseded']
    ok = [x for x in judged if x['recovered']]
    assert judged and rows['recovered (excl. re-pushed)'] == (
        f'{len(ok)}/{len(judged)} ({100.0 * len(ok) / len(judged):.0f}%)')
    recovered = [x for x in pushed if x['recovered']]
    same = sum(x['steps'] == x['extent'] for x in recovered)
    assert rows['recovery time == extent'] == f'{same}/{len(recovered)}'
    for extent in {int(x['extent']) for x in recovered}:
        t = [x['steps'] for x in recovered if int(x['extent']) == extent]
        assert rows[f'extent {extent}'] == f'{statistics.fmean(t):.1f} ({len(t)})'

    ended = [e for e in events if e['kind'] == 'ended']
    assert rows['supervisor: recoveries ended'] == str(len(ended)) and ended
    assert rows['supervisor: nudges'] == str(sum(int(e['nudges'] or 0) for e in ended))
    # Stops once states flow, counted exactly: the recording's stop events logged after the
    # first state (the start-up stop before it reaches the demo's subscriber only when that was
    # discovered in time, so the row leaves it out, by its reason).
    first_state = times[f'{NS}/state'][0]
    stamped = list(zip(events, times[f'{NS}/supervisor_events']))
    after = [e for e, t in stamped if e['kind'] == 'stop' and t > first_state]
    before = [e for e, t in stamped if e['kind'] == 'stop' and t <= first_state]
    assert rows['supervisor: stops after 1st state'] == str(len(after))
    assert all(e['reason'].startswith(STARTUP_STOP_REASONS) for e in before), before
    assert not any(e['reason'].startswith(STARTUP_STOP_REASONS) for e in after), after


def test_the_what_if_from_the_recording_alone_reproduces_every_recorded_command(demo):
    """No params file, no model: the supervisor's recorded ~/config says what it ran."""
    from selfstab_ros.offline.whatif import run_what_if
    _, path = demo
    r = run_what_if(path)
    assert r.parameters_from.startswith('the supervisor config recorded in the log '
                                        f'({NS}/supervisor')
    assert r.recorded_cmds > 0 and r.reproduced_cmds == r.recorded_cmds, r.to_text()
    assert r.disagreements == [] and r.order == 'publish-time'
