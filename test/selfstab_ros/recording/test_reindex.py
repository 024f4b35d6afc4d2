"""``selfstab reindex``: a killed recording is whole again for mcap_ros2 and rosbags."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import Int32, String

from selfstab_ros.cli.reindex import main as reindex_main
from selfstab_ros.recording.bag import open_log
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.writer import McapWriter, WriterConfig

T0 = 1_700_000_000_000_000_000
QOS = dump_offered_qos([QosProfile('keep_last', 10)])


def _killed(target: Path, n: int = 3000) -> tuple[Path, int]:
    """A recording whose writer 'died': copy its files while it is still open."""
    w = McapWriter(target.with_name('live'), WriterConfig(flush_interval=0.01,
                                                          split_size=64 * 1024))
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    e = w.add_topic('/events', 'std_msgs/msg/String')
    for i in range(n):
        t = T0 + i * 1_000_000
        w.write(a, serialize_message(Int32(data=i)), t, t)
        w.write(e, serialize_message(String(data=f'{{"seq": {i}, "pad": "{"x" * 40}"}}')),
                t + 1, t)
    w.flush()
    flushed = sum(w.counts().values())
    shutil.copytree(target.with_name('live'), target)  # every file as a kill leaves it
    w.close()
    return target, flushed


def test_reindex_killed_bag_folder_then_independent_readers_open_it(tmp_path: Path) -> None:
    bag, flushed = _killed(tmp_path / 'killed')
    files = sorted(bag.glob('*.mcap'))
    assert len(files) >= 2 and not (bag / 'metadata.yaml').exists()  # written at close
    with pytest.raises(Exception):  # noqa: B017, PT011 - rosbags refuses it, whatever the type
        AnyReader([bag]).open()
    with pytest.raises(Exception):  # noqa: B017, PT011 - mcap_ros2's summary-based reader too
        with open(files[-1], 'rb') as fh:
            list(make_reader(fh, decoder_factories=[DecoderFactory()])
                 .iter_decoded_messages(log_time_order=True))
    out = subprocess.run([sys.executable, '-m', 'selfstab_ros.cli', 'reindex', str(bag)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'wrote' in out.stdout and 'metadata.yaml' in out.stdout
    assert (files[-1].with_name(files[-1].name + '.orig')).is_file()
    total = 0
    for f in sorted(bag.glob('*.mcap')):
        with open(f, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            stats = reader.get_summary().statistics
            got = [d.data for _, c, _, d in reader.iter_decoded_messages(topics=['/cmd'])]
            assert got == sorted(got)
            total += stats.message_count
    assert total == flushed
    with AnyReader([bag]) as r:
        assert r.message_count == flushed
        ints = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()
                if c.topic == '/cmd']
    assert ints == list(range(len(ints)))
    log = open_log(bag)
    assert log.report.status == 'complete' and log.report.messages == flushed
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == flushed
    # reindexing a whole bag again changes nothing
    assert reindex_main([str(bag), '--no-backup']) == 0


def test_reindex_single_file_and_damaged_refusal(tmp_path: Path, capsys: object) -> None:
    bag, _ = _killed(tmp_path / 'k', n=500)
    f = sorted(bag.glob('*.mcap'))[-1]
    data = f.read_bytes()
    single = tmp_path / 'single.mcap'
    single.write_bytes(data)
    assert open_log(single).report.status == 'INCOMPLETE'
    assert reindex_main([str(single), '--no-backup']) == 0
    assert open_log(single).report.status == 'complete'
    with AnyReader([single]) as r:
        assert r.message_count == open_log(single).report.messages
    bad = tmp_path / 'bad.mcap'
    b = bytearray(data)
    b[len(b) // 2] ^= 0x40
    bad.write_bytes(bytes(b))
    assert reindex_main([str(bad)]) == 1  # a damaged input refused: a verdict
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert 'DAMAGED' in err and '--allow-damaged' in err
    assert reindex_main([str(bad), '--allow-damaged']) == 0
    assert 'dropped: bad.mcap: byte' in capsys.readouterr().err  # type: ignore[attr-defined]
    assert open_log(bad).report.status == 'complete'
