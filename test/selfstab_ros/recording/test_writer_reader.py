"""Writer and reader without ROS nodes: round trips, splitting, damage, other tools' files."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.errors import (
    CorruptRecordingError,
    RecordingError,
)
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.reader import Recording
from selfstab_ros.recording.writer import McapWriter, WriterConfig, split_path

T0 = 1_700_000_000_000_000_000
QOS = dump_offered_qos([QosProfile('keep_last', 10)])


def _write(path: Path, n: int = 500, config: WriterConfig | None = None,
           period_ns: int = 1_000_000) -> McapWriter:
    w = McapWriter(path, config or WriterConfig())
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    b = w.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', offered_qos_profiles=QOS)
    s = w.add_topic('/state', 'std_msgs/msg/Float64MultiArray')
    for i in range(n):
        t = T0 + i * period_ns
        w.write(a, serialize_message(Int32(data=i)), t, t - 7)
        tw = Twist()
        tw.linear.x, tw.angular.z = float(i), -0.5 * i
        w.write(b, serialize_message(tw), t + 1, t - 6)
        w.write(s, serialize_message(Float64MultiArray(data=[float(i), 2.0])), t + 2, t - 5)
    return w


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_round_trip_mcap_reader_and_rosbags(tmp_path: Path, compression: str) -> None:
    path = tmp_path / 'run.mcap'
    summary = _write(path, config=WriterConfig(compression=compression)).close()
    assert summary.messages == 1500 and summary.per_topic == {
        '/cmd': 500, '/cmd_vel': 500, '/state': 500}
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        s = reader.get_summary()
        assert header.profile == 'ros2'
        assert s.statistics.message_count == 1500
        assert {c.message_encoding for c in s.channels.values()} == {'cdr'}
        assert {sc.encoding for sc in s.schemas.values()} == {'ros2msg'}
        for ch in s.channels.values():
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
            assert 'offered_qos_profiles' in ch.metadata
        assert {c.compression for c in s.chunk_indexes} == {'' if compression == 'none'
                                                           else compression}
        got = {'/cmd': [], '/cmd_vel': [], '/state': []}
        for _, ch, msg, dec in reader.iter_decoded_messages(log_time_order=False):
            got[ch.topic].append((msg.log_time, msg.publish_time, dec))
    assert [d.data for _, _, d in got['/cmd']] == list(range(500))
    assert [d.linear.x for _, _, d in got['/cmd_vel']] == [float(i) for i in range(500)]
    assert got['/cmd'][3][:2] == (T0 + 3_000_000, T0 + 3_000_000 - 7)
    # rosbags: its own parser of our schema texts, and its own CDR decoder
    with AnyReader([path]) as r:
        assert r.message_count == 1500
        states = [r.deserialize(raw, c.msgtype).data.tolist()
                  for c, _, raw in r.messages() if c.topic == '/state']
        qos = next(c for c in r.connections if c.topic == '/cmd').ext.offered_qos_profiles
    assert states == [[float(i), 2.0] for i in range(500)]
    assert qos[0].depth == 10


def test_rosbag2_metadata_record_agrees_with_file(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    _write(path, n=10).close()
    with open(path, 'rb') as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    info = yaml.safe_load(meta['rosbag2']['serialized_metadata'])
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == 30 and info['relative_file_paths'] == ['run.mcap']
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/cmd']['message_count'] == 10
    assert topics['/cmd']['topic_metadata']['type'] == 'std_msgs/msg/Int32'
    assert topics['/cmd']['topic_metadata']['offered_qos_profiles'][0]['history'] == 'keep_last'
    assert info['starting_time']['nanoseconds_since_epoch'] == T0
    assert info['duration']['nanoseconds'] == 9_000_000 + 2
    assert meta['selfstab_recorder']['flush_interval'] == '1.0'


def test_split_by_size_and_duration(tmp_path: Path) -> None:
    by_size = _write(tmp_path / 'size.mcap', n=4000,
                     config=WriterConfig(split_size=64 * 1024, chunk_size=16 * 1024,
                                         compression='none')).close()
    assert len(by_size.files) >= 3 and by_size.messages == 12000
    assert by_size.files[1].path == split_path(tmp_path / 'size.mcap', 1)
    total = sum(Recording(f.path).report.messages for f in by_size.files)
    assert total == 12000
    for f in by_size.files:
        assert Recording(f.path).report.complete
    by_time = _write(tmp_path / 'time.mcap', n=3000,
                     config=WriterConfig(split_duration=1.0)).close()
    assert len(by_time.files) == 3
    assert [f.messages for f in by_time.files] == [3000, 3000, 3000]
    with AnyReader([f.path for f in by_time.files]) as r:
        assert r.message_count == 9000


def test_flush_interval_bounds_open_chunk(tmp_path: Path) -> None:
    # 1 ms apart, flush every 0.1 s: a chunk at least every ~100 messages per topic
    summary = _write(tmp_path / 'f.mcap', n=1000, config=WriterConfig(flush_interval=0.1)).close()
    rec = Recording(summary.paths[0])
    assert rec.report.chunks >= 9 and rec.report.messages == 3000


def test_truncated_file_recovers_complete_chunks(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    _write(path, n=2000, config=WriterConfig(flush_interval=0.1)).close()
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 2 // 3])
    rec = Recording(cut)
    r = rec.report
    assert not r.complete and r.lost_bytes > 0 and 0 < r.messages < 6000
    assert any('truncated' in w for w in r.warnings)
    assert r.status != 'complete'  # INCOMPLETE, or DAMAGED when the cut is inside a chunk
    assert r.status in r.describe() and 'flushed at least every 0.1 s' in r.describe()
    cmds = [m for m in rec.messages(['/cmd'])]
    decode = rec.decoder('/cmd')
    assert [decode(m.data).data for m in cmds] == list(range(len(cmds)))


def test_corrupt_chunk_is_skipped_with_warning(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    _write(path, n=2000, config=WriterConfig(flush_interval=0.1, compression='none')).close()
    data = bytearray(path.read_bytes())
    first_rec = Recording(path)
    first = first_rec.report
    chunk = sorted(first_rec.segments)[len(first_rec.segments) // 2].offset
    data[chunk + 200] ^= 0xFF  # inside a chunk's records
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    r = Recording(bad).report
    assert r.bad_chunks == 1 and any('CRC' in w or 'crc' in w for w in r.warnings)
    assert 0 < r.messages < first.messages


def test_not_mcap_missing_and_empty(tmp_path: Path) -> None:
    (tmp_path / 'x.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(CorruptRecordingError, match='not an MCAP file'):
        Recording(tmp_path / 'x.mcap')
    (tmp_path / 'e.mcap').write_bytes(b'')
    with pytest.raises(CorruptRecordingError, match='empty'):
        Recording(tmp_path / 'e.mcap')
    with pytest.raises(RecordingError, match='does not exist'):
        Recording(tmp_path / 'missing.mcap')


def test_unknown_schema_and_missing_topic_warn(tmp_path: Path) -> None:
    path = tmp_path / 'foreign.mcap'
    with open(path, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='', library='test')
        sid = w.register_schema('pkg.Thing', 'protobuf', b'\x00\x01')
        cid = w.register_channel('/thing', 'protobuf', sid)
        nid = w.register_channel('/noschema', 'cdr', 0)
        w.add_message(cid, T0, b'\x08\x01', T0)
        w.add_message(nid, T0 + 1, serialize_message(String(data='x')), T0 + 1)
        w.finish()
    rec = Recording(path)
    assert rec.report.complete and rec.report.messages == 2
    assert rec.decoder('/thing') is None and rec.decoder('/noschema') is None
    assert list(rec.messages(['/nowhere'])) == []
    text = '\n'.join(rec.report.warnings)
    assert 'protobuf' in text and 'schema 0 is missing' in text and '/nowhere' in text


def test_an_interrupted_open_still_finishes_the_file(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    # A Ctrl-C while the writer writes its first records: the file exists, the constructor
    # raises KeyboardInterrupt. What is left on disk is an empty recording, footer included.
    from selfstab_ros.recording import writer

    def interrupted(*args: object) -> dict[str, str]:
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, 'with_crc', interrupted)  # called once the McapFile is open
    path = tmp_path / 'interrupted.mcap'
    with pytest.raises(KeyboardInterrupt):
        McapWriter(path)
    report = Recording(path).report
    assert report.complete and report.messages == 0


def test_writer_rejects_bad_config_and_use_after_close(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='compression'):
        WriterConfig(compression='gzip')
    with pytest.raises(ConfigError, match='split_size'):
        WriterConfig(split_size=100)
    w = McapWriter(tmp_path / 'a.mcap')
    w.add_topic('/a', 'std_msgs/msg/Int32')
    with pytest.raises(RecordingError, match='twice'):
        w.add_topic('/a', 'std_msgs/msg/Int32')
    w.close()
    with pytest.raises(RecordingError, match='closed'):
        w.add_topic('/b', 'std_msgs/msg/Int32')
    with pytest.raises(RecordingError, match='cannot create'):
        McapWriter(tmp_path / 'a.mcap' / 'inside-a-file.mcap')


def test_file_written_by_rosbags_rosbag2_writer_is_read(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as BagWriter
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    Int = store.types['std_msgs/msg/Int32']
    bag = tmp_path / 'bag'
    with BagWriter(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/cmd', 'std_msgs/msg/Int32', typestore=store)
        for i in range(50):
            w.write(conn, T0 + i, store.serialize_cdr(Int(data=i), 'std_msgs/msg/Int32'))
    (mcap_file,) = bag.glob('*.mcap')
    rec = Recording(mcap_file)
    assert rec.report.complete and rec.report.messages == 50
    decode = rec.decoder('/cmd')
    assert [decode(m.data).data for m in rec.messages()] == list(range(50))
    assert 'int32 data' in rec.topics['/cmd'].schema_text


def test_file_layer_validates_with_crcs_indexes_and_late_topics(tmp_path: Path) -> None:
    from mcap.stream_reader import StreamReader
    path = tmp_path / 'late.mcap'
    w = _write(path, n=300, config=WriterConfig(flush_interval=0.05))
    late = w.add_topic('/late', 'std_msgs/msg/String')  # a channel added between chunks
    for i in range(20):
        t = T0 + (300 + i) * 1_000_000
        w.write(late, serialize_message(String(data=str(i))), t, t)
    w.close()
    with open(path, 'rb') as fh:
        records = list(StreamReader(fh, validate_crcs=True).records)  # chunk and summary CRCs
    assert sum(type(r).__name__ == 'Message' for r in records) == 920
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        late_msgs = [d.data for _, _, _, d in reader.iter_decoded_messages(topics=['/late'])]
        chunks = reader.get_summary().chunk_indexes
    assert times == sorted(times) and len(times) == 920
    assert late_msgs == [str(i) for i in range(20)] and len(chunks) >= 3
    # schemas and channels are at top level: a file cut before its first chunk ends still
    # names its topics
    head = tmp_path / 'head.mcap'
    head.write_bytes(path.read_bytes()[:chunks[0].chunk_start_offset + 20])
    assert set(Recording(head).topics) == {'/cmd', '/cmd_vel', '/state'}
