"""The recorder node in one process: real rclpy, private Context, real DDS on loopback."""
from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.reader import Recording
from selfstab_ros.ros.recorder import DEFAULT_TOPICS, RecorderNode
from selfstab_ros.testing import RosHarness

TIMEOUT = 15.0


class Ros(RosHarness):
    """A private context and a SingleThreadedExecutor spun in this thread."""


@pytest.fixture
def ros() -> Iterator[Ros]:
    r = Ros()
    yield r
    r.close()


def recorder(ros: Ros, path: Path, **params: object) -> RecorderNode:
    overrides = [Parameter('output', value=str(path)), Parameter('status_period', value=0.0)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(RecorderNode(context=ros.context, parameter_overrides=overrides))


def wait_matched(ros: Ros, pubs: list, timeout: float = TIMEOUT) -> None:
    assert ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), timeout)


def sample_messages(n: int) -> dict[str, list]:
    # the latched supervisor/config has a test of its own
    msgs: dict[str, list] = {t: [] for t in DEFAULT_TOPICS if t != 'supervisor/config'}
    for i in range(n):
        msgs['state'].append(Float64MultiArray(data=[float(i), i * 0.25 - 3.0]))
        msgs['nominal_cmd'].append(Int32(data=i % 4))
        msgs['cmd'].append(Int32(data=-1 if i % 7 == 0 else i % 4))
        arr = DiagnosticArray()
        arr.header.stamp.sec = i
        arr.status = [DiagnosticStatus(level=bytes([i % 3]), name='supervisor',
                                       message=f'step {i}',
                                       values=[KeyValue(key='d_z', value=str(i / 3))])]
        msgs['/diagnostics'].append(arr)
        for topic in ('supervisor_events', 'perturbations', 'episodes'):
            msgs[topic].append(String(data=json.dumps({'seq': i, 'stamp': i * 0.1,
                                                       'kind': topic, 'extent': i})))
    return msgs


def test_a_latched_topic_published_before_the_recorder_started_is_recorded(
        ros: Ros, tmp_path: Path) -> None:
    """The supervisor's ~/config is published once, latched, typically before a recorder
    exists: the recorder subscribes transient local and gets that message."""
    talker = ros.add(Node('supervisor', context=ros.context))
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = talker.create_publisher(String, '~/config', latched)
    pub.publish(String(data=json.dumps({'seq': 0, 'format': 'selfstab-supervisor-config'})))
    rec = recorder(ros, tmp_path / 'run.mcap')  # its default topics and types
    assert ros.spin_until(lambda: rec.status().received >= 1)
    summary = rec.close()
    by_topic = {s.topic: s for s in summary.topics}
    assert by_topic['/supervisor/config'].written == 1 and summary.dropped == 0
    assert 'transient_local' in by_topic['/supervisor/config'].qos


def test_round_trip_default_topics(ros: Ros, tmp_path: Path) -> None:
    """Record every default topic, read back with two decoders: every message equal."""
    n = 40
    talker = ros.add(Node('talker', context=ros.context))
    types = {'state': Float64MultiArray, 'nominal_cmd': Int32, 'cmd': Int32,
             '/diagnostics': DiagnosticArray, 'supervisor_events': String,
             'perturbations': String, 'episodes': String}
    pubs = {t: talker.create_publisher(c, t, QoSProfile(depth=100)) for t, c in types.items()}
    # state, nominal_cmd and cmd have no configured type: found in the graph
    rec = recorder(ros, tmp_path / 'run.mcap', discovery_period=0.1)
    wait_matched(ros, list(pubs.values()))
    sent = sample_messages(n)
    before = time.time_ns()
    for i in range(n):
        for topic, pub in pubs.items():
            pub.publish(sent[topic][i])
        ros.executor.spin_once(timeout_sec=0)
    assert ros.spin_until(lambda: rec.status().received == n * len(pubs))
    summary = rec.close()
    after = time.time_ns()
    assert summary.received == summary.written == n * len(pubs) and summary.dropped == 0
    assert summary.unsubscribed == ()
    by_topic = {s.topic: s for s in summary.topics}
    assert by_topic['/supervisor_events'].sent == n and by_topic['/state'].sent is None
    assert by_topic['/state'].type == 'std_msgs/msg/Float64MultiArray'

    path = Path(summary.files[0])
    expected = {('/' + t).replace('//', '/'): ms for t, ms in sent.items()}
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        got: dict[str, list] = {}
        for _, ch, msg, dec in reader.iter_decoded_messages(log_time_order=False):
            got.setdefault(ch.topic, []).append((msg, dec))
            assert before <= msg.publish_time <= msg.log_time <= after
        stats = reader.get_summary().statistics
        metas = {m.name: m.metadata for m in reader.iter_metadata()}
    assert stats.message_count == n * len(pubs)
    for topic, msgs in expected.items():
        # rclpy's own deserializer on the recorded bytes gives back every message sent
        cls = type(msgs[0])
        assert [deserialize_message(m.data, cls) for m, _ in got[topic]] == msgs, topic
    assert [list(d.data) for _, d in got['/state']] == [list(m.data) for m in sent['state']]
    assert [d.status[0].message for _, d in got['/diagnostics']] == [
        m.status[0].message for m in sent['/diagnostics']]
    assert [d.data for _, d in got['/cmd']] == [m.data for m in sent['cmd']]
    status = json.loads(metas['selfstab_recorder_status']['summary'])
    assert status['dropped'] == 0 and status['received'] == n * len(pubs)

    with AnyReader([path]) as r:  # rosbags: independent schema parser and CDR decoder
        decoded: dict[str, list] = {}
        for conn, _, raw in r.messages():
            decoded.setdefault(conn.topic, []).append(r.deserialize(raw, conn.msgtype))
    assert [m.data.tolist() for m in decoded['/state']] == [list(m.data) for m in sent['state']]
    assert [m.data for m in decoded['/episodes']] == [m.data for m in sent['episodes']]
    assert [m.status[0].values[0].value for m in decoded['/diagnostics']] == [
        m.status[0].values[0].value for m in sent['/diagnostics']]


def test_sequence_gaps_are_reported(ros: Ros, tmp_path: Path) -> None:
    talker = ros.add(Node('gappy', context=ros.context))
    pub = talker.create_publisher(String, 'supervisor_events', QoSProfile(depth=100))
    rec = recorder(ros, tmp_path / 'gaps.mcap', topics=['supervisor_events'])
    wait_matched(ros, [pub])
    for seq in (0, 1, 2, 5, 6, 0, 1):  # 3 and 4 never arrive; then the publisher restarts
        pub.publish(String(data=json.dumps({'seq': seq, 'kind': 'started'})))
    assert ros.spin_until(lambda: rec.status().received == 7)
    s = rec.close()
    assert s.written == 7 and s.missing == 2 and s.dropped == 2
    (topic,) = s.topics
    assert topic.sent == 9 and topic.received == 7


def test_in_process_timer_publisher_on_same_executor(ros: Ros, tmp_path: Path) -> None:
    """The demo's pattern: a timer-driven publisher and the recorder on one executor."""
    talker = ros.add(Node('timed', context=ros.context))
    pub = talker.create_publisher(Twist, 'cmd_vel', QoSProfile(depth=1000))
    rec = recorder(ros, tmp_path / 'timed.mcap', topics=['cmd_vel'],
                   types=['cmd_vel=geometry_msgs/msg/Twist'], split_duration=0.25)
    wait_matched(ros, [pub])
    count = [0]

    def tick() -> None:
        for _ in range(5):
            m = Twist()
            m.linear.x = float(count[0])
            pub.publish(m)
            count[0] += 1

    timer = talker.create_timer(0.002, tick)
    ros.spin_until(lambda: count[0] >= 1000, timeout=TIMEOUT)
    timer.cancel()
    assert ros.spin_until(lambda: rec.status().received >= count[0])
    s = rec.close()
    assert s.written == count[0] >= 1000 and s.dropped == 0
    assert len(s.files) >= 2  # split by duration
    xs = []
    for f in s.files:
        r = Recording(f)
        assert r.report.complete
        decode = r.decoder('/cmd_vel')
        xs += [decode(m.data).linear.x for m in r.messages()]
    assert xs == [float(i) for i in range(count[0])]


def test_bad_parameters_are_clear(ros: Ros, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='topic=pkg/msg/Type'):
        RecorderNode(context=ros.context, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'a.mcap')),
            Parameter('types', value=['state:std_msgs/msg/Int32'])])
    with pytest.raises(ConfigError, match='compression'):
        RecorderNode(context=ros.context, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'b.mcap')),
            Parameter('compression', value='gzip')])


def test_a_start_up_that_ends_early_still_finishes_the_file(ros: Ros, tmp_path: Path) -> None:
    # What a Ctrl-C while the recorder starts does: an exception after the file was opened.
    opened: list[RecorderNode] = []

    def interrupt(node: RecorderNode) -> None:
        opened.append(node)
        raise KeyboardInterrupt

    path = tmp_path / 'early.mcap'
    with pytest.raises(KeyboardInterrupt):
        RecorderNode(context=ros.context, on_open=interrupt, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('status_period', value=0.0)])
    assert Recording(path).report.complete
    summary = opened[0].close()  # the summary, once more, as main prints it
    assert summary.files == (str(path),) and summary.written == 0
    opened[0].destroy_node()


def test_unknown_type_is_logged_not_fatal(ros: Ros, tmp_path: Path) -> None:
    rec = recorder(ros, tmp_path / 'u.mcap', topics=['weird', 'ok'],
                   types=['weird=no_such_pkg/msg/Thing', 'ok=std_msgs/msg/Int32'])
    s = rec.close()
    assert '/weird' in s.unsubscribed and Recording(s.files[0]).report.complete


def test_multithreaded_executor_records_everything(tmp_path: Path) -> None:
    """The recorder also runs on a MultiThreadedExecutor (its callbacks stay serialized)."""
    from rclpy.executors import MultiThreadedExecutor
    ctx = Context()
    rclpy.init(context=ctx)
    ex = MultiThreadedExecutor(num_threads=2, context=ctx)
    try:
        talker = Node('mt_talker', context=ctx)
        pub = talker.create_publisher(String, 'episodes', QoSProfile(depth=1000))
        rec = RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'mt.mcap')),
            Parameter('topics', value=['episodes']), Parameter('status_period', value=0.0)])
        ex.add_node(talker)
        ex.add_node(rec)
        end = time.monotonic() + TIMEOUT
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        for i in range(500):
            pub.publish(String(data=json.dumps({'seq': i})))
        while rec.status().received < 500 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        summary = rec.close()
        assert summary.written == 500 and summary.dropped == 0
        r = Recording(summary.files[0])
        decode = r.decoder('/episodes')
        assert [json.loads(decode(m.data).data)['seq'] for m in r.messages()] == list(range(500))
        rec.destroy_node()
        talker.destroy_node()
    finally:
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


def test_best_effort_publisher_with_configured_type_is_recorded(ros: Ros, tmp_path: Path,
                                                                capsys: object) -> None:
    """The issue's failing case: types configured, a best-effort sensor publisher appears later.

    The recorder subscribed reliable before any publisher existed; it now re-subscribes best
    effort (as rosbag2 adapts), counts the incompatible-QoS event, and says so in the summary,
    the file and /diagnostics. Before: 0 of 251 recorded, "dropped 0".
    """
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    path = tmp_path / 'odom.mcap'
    rec = recorder(ros, path, topics=['odom', 'plain'], discovery_period=0.2,
                   types=['odom=nav_msgs/msg/Odometry', 'plain=std_msgs/msg/Int32'])
    assert rec.status().topics[0].qos == 'reliable/volatile'
    diags: list[DiagnosticArray] = []
    sensor = ros.add(Node('sensor', context=ros.context))
    sensor.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    odom = sensor.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
    plain = sensor.create_publisher(Int32, 'plain', QoSProfile(depth=10))  # stays reliable
    wait_matched(ros, [odom, plain])
    assert ros.spin_until(lambda: any(
        kv.key == 'incompatible_qos' and int(kv.value) >= 1
        for d in diags for s in d.status for kv in s.values), what='/diagnostics')
    sent = 251
    for i in range(sent):
        msg = Odometry()
        msg.pose.pose.position.x = float(i)
        odom.publish(msg)
        plain.publish(Int32(data=i))
        ros.executor.spin_once(timeout_sec=0.002)
    ros.spin_until(lambda: rec.status().received >= 2 * sent, timeout=5.0)
    s = rec.close()
    by_topic = {t.topic: t for t in s.topics}
    assert by_topic['/odom'].written == sent and by_topic['/plain'].written == sent
    assert by_topic['/odom'].qos == 'best_effort/volatile' and by_topic['/odom'].resubscribed == 1
    assert by_topic['/odom'].incompatible_qos >= 1 and s.incompatible_qos >= 1
    assert by_topic['/plain'].qos == 'reliable/volatile' and by_topic['/plain'].resubscribed == 0
    assert 'incompatible_qos' in s.to_json()
    diag = diags[-1].status[0]
    assert diag.level == DiagnosticStatus.WARN and 'incompatible QoS' in diag.message
    r = Recording(path)
    ch = r.topics['/odom']
    assert 'best_effort' in ch.metadata['offered_qos_profiles']
    assert r.report.per_topic['/odom'] == sent
    assert json.loads(r.report.recorder_status)['incompatible_qos'] >= 1
    from selfstab_ros.cli.replay import main as replay_main
    assert replay_main([str(path), '--info']) == 0
    out = capsys.readouterr().out  # type: ignore[attr-defined]
    assert re.search(r'incompatible QoS events [1-9]\d* \(/odom: [1-9]', out), out


def test_output_without_mcap_suffix_is_a_bag_folder(ros: Ros, tmp_path: Path) -> None:
    from selfstab_ros.recording.bag import open_log
    bag = tmp_path / 'runbag'
    rec = recorder(ros, bag, topics=['bagged'], types=['bagged=std_msgs/msg/Int32'])
    talker = ros.add(Node('bag_talker', context=ros.context))
    pub = talker.create_publisher(Int32, 'bagged', QoSProfile(depth=100))
    wait_matched(ros, [pub])
    for i in range(20):
        pub.publish(Int32(data=i))
    assert ros.spin_until(lambda: rec.status().received == 20)
    s = rec.close()
    assert s.files == (str(bag / 'runbag_0.mcap'),) and (bag / 'metadata.yaml').is_file()
    log = open_log(bag)
    assert log.report.status == 'complete' and log.report.per_topic == {'/bagged': 20}
