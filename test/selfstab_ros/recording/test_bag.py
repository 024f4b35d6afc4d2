"""``open_log``: single files, split sets and rosbag2 bag folders, in log-time order."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as BagReader
from std_msgs.msg import Int32, String

from selfstab_ros.recording.bag import open_log
from selfstab_ros.recording.bagmeta import REQUIRED
from selfstab_ros.recording.errors import CorruptRecordingError, RecordingError
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.writer import McapWriter, WriterConfig

T0 = 1_700_000_000_000_000_000
QOS = dump_offered_qos([QosProfile('keep_last', 10)])


def _topic_by_topic(path: Path, n: int = 200) -> None:
    """A foreign-style file written topic by topic: file order is not log-time order."""
    w = McapWriter(path, WriterConfig(chunk_size=4096, flush_interval=0))
    a = w.add_topic('/a', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    b = w.add_topic('/b', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    for i in range(n):
        w.write(a, serialize_message(Int32(data=i)), T0 + 2 * i * 1000, T0)
    for i in range(n):
        w.write(b, serialize_message(Int32(data=i)), T0 + (2 * i + 1) * 1000, T0)
    w.close()


def test_single_file_in_log_time_order_across_channels(tmp_path: Path) -> None:
    path = tmp_path / 'tbt.mcap'
    _topic_by_topic(path)
    log = open_log(path)
    assert log.report.status == 'complete' and not log.report.damaged
    msgs = list(log.messages())
    assert len(msgs) == 400
    assert [m.log_time for m in msgs] == sorted(m.log_time for m in msgs)
    assert [m.topic for m in msgs[:4]] == ['/a', '/b', '/a', '/b']
    # the file order really was topic by topic
    assert [m.topic for m in log.recordings[0].messages()][199:201] == ['/a', '/b']
    window = list(log.messages(['/b'], start_ns=T0 + 101_000, end_ns=T0 + 141_000))
    decode = log.decoder('/b')
    assert decode is not None
    assert [decode(m.data).data for m in window] == list(range(50, 71))


def test_split_recording_is_one_log(tmp_path: Path) -> None:
    w = McapWriter(tmp_path / 'run.mcap', WriterConfig(split_duration=0.5))
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    s = w.add_topic('/events', 'std_msgs/msg/String')
    for i in range(300):
        t = T0 + i * 5_000_000
        w.write(a, serialize_message(Int32(data=i)), t, t)
        w.write(s, serialize_message(String(data=f'{{"seq": {i}}}')), t + 1, t)
    summary = w.close()
    assert len(summary.files) == 3
    log = open_log(tmp_path / 'run.mcap')
    assert log.paths == summary.paths and log.report.messages == 600
    decode = log.decoder('/cmd')
    assert decode is not None
    assert [decode(m.data).data for m in log.messages(['/cmd'])] == list(range(300))
    assert log.sequence_summary() == {'/events': (0, 299, 300)}
    # a single split file is not mistaken for the whole recording's start
    assert open_log(summary.paths[1]).paths == (summary.paths[1],)


def test_bag_folder_written_is_read_by_rosbags_and_us(tmp_path: Path) -> None:
    bag = tmp_path / 'mybag'
    w = McapWriter(bag, WriterConfig(split_size=16384, chunk_size=4096, compression='none'))
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    for i in range(3000):
        w.write(a, serialize_message(Int32(data=i)), T0 + i * 1000, T0)
    summary = w.close()
    assert len(summary.files) >= 3
    assert summary.paths[0] == bag / 'mybag_0.mcap'
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert set(REQUIRED) <= set(info)
    assert info['relative_file_paths'] == [p.name for p in summary.paths]
    assert info['message_count'] == 3000
    with BagReader(bag) as r:  # rosbags' own rosbag2 reader of the folder
        assert r.message_count == 3000 and r.duration == 2999 * 1000 + 1
        assert [c.topic for c in r.connections] == ['/cmd']
    with AnyReader([bag]) as r:
        ints = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()]
    assert ints == list(range(3000))
    for source in (bag, bag / 'metadata.yaml'):
        log = open_log(source)
        assert log.report.status == 'complete' and log.report.messages == 3000
        assert log.report.metadata_file == bag / 'metadata.yaml'


def test_folder_written_by_rosbags_opens_directly(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as BagWriter
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    cls = store.types['std_msgs/msg/Int32']
    bag = tmp_path / 'foreign'
    with BagWriter(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        x = w.add_connection('/x', 'std_msgs/msg/Int32', typestore=store)
        y = w.add_connection('/y', 'std_msgs/msg/Int32', typestore=store)
        for i in range(100):  # written topic by topic
            w.write(x, T0 + 2 * i, store.serialize_cdr(cls(data=i), 'std_msgs/msg/Int32'))
        for i in range(100):
            w.write(y, T0 + 2 * i + 1, store.serialize_cdr(cls(data=i), 'std_msgs/msg/Int32'))
    log = open_log(bag)
    assert not log.report.damaged, log.report.describe()
    msgs = list(log.messages())
    assert [m.log_time for m in msgs] == [T0 + k for k in range(200)]
    assert log.topics['/x'].type == 'std_msgs/msg/Int32'


def test_bag_folder_problems_are_damage_or_clean_errors(tmp_path: Path) -> None:
    bag = tmp_path / 'b'
    w = McapWriter(bag, WriterConfig(split_size=16384, chunk_size=4096, compression='none'))
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    for i in range(3000):
        w.write(a, serialize_message(Int32(data=i)), T0 + i * 1000, T0)
    paths = w.close().paths
    paths[-1].unlink()
    report = open_log(bag).report
    assert report.damaged and any('does not exist' in p for p in report.problems)
    meta = bag / 'metadata.yaml'
    text = meta.read_text()
    data = yaml.safe_load(text)
    data['rosbag2_bagfile_information']['relative_file_paths'].pop()  # drop it from the list
    meta.write_text(yaml.safe_dump(data))
    report = open_log(bag).report
    assert report.damaged and any('says 3000 messages' in p for p in report.problems)
    meta.write_text('rosbag2_bagfile_information: [1, 2')
    with pytest.raises(CorruptRecordingError, match='not valid YAML'):
        open_log(bag)
    meta.write_text(text.replace('storage_identifier: mcap', 'storage_identifier: sqlite3'))
    with pytest.raises(RecordingError, match='sqlite3'):
        open_log(bag)
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(RecordingError, match='not a bag'):
        open_log(empty)


def test_log_is_a_drop_in_for_the_what_if_over_a_split_bag(tmp_path: Path) -> None:
    """The what-if reads a split bag folder through ``open_log`` as it reads one file."""
    from selfstab_ros.offline import whatif
    from selfstab_ros.recording.schemas import MessageSchema
    from selfstab_ros.testing.synthetic import grid_model, run_truth
    truth = run_truth(tmp_path / 'grid.mcap', seconds=10, rate=50, seed=3)
    model = grid_model(tmp_path / 'model.npz')
    single = open_log(truth.path)
    bag = tmp_path / 'gridbag'
    w = McapWriter(bag, WriterConfig(split_duration=3.0))
    ids = {ch.topic: w.add_topic(ch.topic, MessageSchema(ch.type, ch.schema_text,
                                                         ch.metadata['topic_type_hash']),
                                 offered_qos_profiles=ch.metadata['offered_qos_profiles'],
                                 type_hash=ch.metadata['topic_type_hash'])
           for ch in single.channels.values()}
    for m in single.messages():
        w.write(ids[m.topic], m.data, m.log_time, m.publish_time)
    assert len(w.close().files) >= 3
    expected = whatif.run_what_if(truth.path, model, png=None).to_dict()
    got = whatif.run_what_if(bag, model, png=None).to_dict()
    assert got['states'] == expected['states'] == truth.steps
    for key in ('file', 'warnings'):
        del got[key], expected[key]
    assert got == expected
