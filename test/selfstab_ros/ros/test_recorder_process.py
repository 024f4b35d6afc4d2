"""The recorder as its own process: SIGINT/SIGTERM finish the file, SIGKILL loses one chunk."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.recording.reader import Recording

TIMEOUT = 20.0


def start_recorder(path: Path, topic: str, flush: float = 0.2) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, '-c', 'from selfstab_ros.ros.recorder import main; main()',
         '--ros-args', '-p', f'output:={path}', '-p', f'topics:=[{topic}]',
         '-p', f"types:=['{topic}=std_msgs/msg/String']", '-p', f'flush_interval:={flush}',
         '-p', 'status_period:=0.0'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))


@pytest.fixture
def talker() -> Iterator[Node]:
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('process_talker', context=ctx)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def publish(wait_until, node: Node, topic: str, n: int, rate: float,
            first: int = 0) -> tuple[object, int]:
    """Publish ``n`` messages at ``rate`` once the recorder subscribed; return when it has them.

    The recorder's subscription is reliable, so it has every message once the publisher's
    writer saw each acknowledged.
    """
    pub = node.create_publisher(String, topic, QoSProfile(depth=1000))
    wait_until(lambda: pub.get_subscription_count() >= 1, TIMEOUT, 'the recorder subscribing')
    for i in range(first, first + n):
        pub.publish(String(data=json.dumps({'seq': i, 'kind': 'x'})))
        time.sleep(1.0 / rate)  # the pace of a topic, not a wait
    assert pub.wait_for_all_acked(Duration(seconds=TIMEOUT)), 'the recorder never took them'
    return pub, n


def on_disk(path: Path) -> int:
    """Messages in the complete chunks of a file being written (0 before its first chunk)."""
    try:
        return Recording(path).report.messages
    except (RecordingError, OSError):
        return 0


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_file(tmp_path: Path, talker: Node, sig: signal.Signals,
                              wait_until) -> None:
    path = tmp_path / 'run.mcap'
    proc = start_recorder(path, f'sig_{sig.value}')
    try:
        publish(wait_until, talker, f'sig_{sig.value}', 200, 1000.0)  # all 200 with the recorder
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['written'] == 200 and summary['dropped'] == 0, err
    rec = Recording(path)
    assert rec.report.complete and rec.report.messages == 200
    assert rec.report.statistics_messages == 200


def test_sigkill_keeps_complete_chunks_and_reports_loss(tmp_path: Path, talker: Node,
                                                        wait_until) -> None:
    path = tmp_path / 'killed.mcap'
    proc = start_recorder(path, 'killme', flush=0.2)
    try:
        _, sent = publish(wait_until, talker, 'killme', 300, 500.0)  # ~0.6 s
        # every message in a written chunk (the recorder flushes every 0.2 s)
        wait_until(lambda: on_disk(path) >= sent, TIMEOUT, 'the chunks on disk')
        # these sit in the open chunk when the recorder dies
        publish(wait_until, talker, 'killme', 20, 10_000.0, first=300)
        proc.kill()
        proc.wait(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    rec = Recording(path)
    report = rec.report
    assert not report.complete and report.chunks >= 1
    assert report.messages >= sent  # everything older than the flush interval survived
    text = report.describe()
    assert 'INCOMPLETE' in text and 'flushed at least every 0.2 s' in text
    decode = rec.decoder('/killme')
    seqs = [json.loads(decode(m.data).data)['seq'] for m in rec.messages()]
    assert seqs == list(range(len(seqs)))
    # the replay tool reads it too, and says so
    out = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', 'replay', str(path),
                          '--info'], capture_output=True, text=True, timeout=TIMEOUT)
    assert out.returncode == 0 and 'INCOMPLETE' in out.stdout
    assert f'/killme: 0..{len(seqs) - 1}, {len(seqs)} messages, 0 missing' in out.stdout


def test_sigkilled_bag_folder_reindexed_opens_in_mcap_ros2_and_rosbags(
        tmp_path: Path, talker: Node, wait_until) -> None:
    """A recorder writing a bag folder is SIGKILLed; ``selfstab reindex`` makes it whole."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from selfstab_ros.recording.bag import open_log
    bag = tmp_path / 'killedbag'  # no .mcap suffix: a rosbag2 bag folder
    proc = start_recorder(bag, 'killbag', flush=0.1)
    try:
        publish(wait_until, talker, 'killbag', 200, 500.0)
        wait_until(lambda: sum(on_disk(f) for f in bag.glob('*.mcap')) >= 200, TIMEOUT,
                   'every message in a written chunk')  # the recorder flushes every 0.1 s
        proc.kill()
        proc.wait(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not (bag / 'metadata.yaml').exists()
    assert open_log(bag).report.status == 'INCOMPLETE'
    out = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', 'reindex', str(bag)],
                         capture_output=True, text=True, timeout=TIMEOUT)
    assert out.returncode == 0, out.stderr
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        seqs = [json.loads(d.data)['seq'] for _, _, _, d in reader.iter_decoded_messages()]
    assert seqs == list(range(200))
    with AnyReader([bag]) as r:
        assert r.message_count == 200
    assert open_log(bag).report.status == 'complete'
