"""Corrupt input: a bounded fuzz of damaged copies, and each kind of damage named."""
from __future__ import annotations

from pathlib import Path

import pytest
from mcap.opcode import Opcode
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.cli.replay import main as replay_main
from selfstab_ros.recording.bag import open_log
from selfstab_ros.recording.errors import CorruptRecordingError
from selfstab_ros.recording.fuzz import info_status, mutations, record_starts
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.reader import Recording
from selfstab_ros.recording.writer import McapWriter, WriterConfig

T0 = 1_700_000_000_000_000_000
QOS = dump_offered_qos([QosProfile('keep_last', 10)])


def _base(path: Path, compression: str = 'zstd') -> bytes:
    w = McapWriter(path, WriterConfig(flush_interval=0.05, compression=compression))
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=QOS)
    s = w.add_topic('/state', 'std_msgs/msg/Float64MultiArray', offered_qos_profiles=QOS)
    e = w.add_topic('/events', 'std_msgs/msg/String')
    for i in range(206):
        t = T0 + i * 2_000_000
        w.write(a, serialize_message(Int32(data=i)), t, t)
        w.write(s, serialize_message(Float64MultiArray(data=[float(i), 1.0])), t + 1, t)
        if i % 10 == 0:
            w.write(e, serialize_message(String(data=f'{{"seq": {i // 10}}}')), t + 2, t)
    w.close()
    return path.read_bytes()


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_fuzzed_copies_never_crash_hang_or_pass_as_complete(tmp_path: Path, capsys: object,
                                                            compression: str) -> None:
    data = _base(tmp_path / 'base.mcap', compression)
    assert open_log(tmp_path / 'base.mcap').report.status == 'complete'
    statuses: dict[str, int] = {}
    for label, mutated in mutations(data, 100, seed=14 if compression == 'zstd' else 41):
        path = tmp_path / 'm.mcap'
        path.write_bytes(mutated)
        code = replay_main([str(path), '--info'])  # any traceback fails the test
        out, err = capsys.readouterr()  # type: ignore[attr-defined]
        if code == 2 and not out and 'selfstab replay: error:' in err:  # not MCAP: one line
            lines = [line for line in err.splitlines() if line.strip()]
            assert len(lines) == 1 and str(path) in lines[0] and 'byte' in lines[0], err
            statuses['error'] = statuses.get('error', 0) + 1
            continue
        status = info_status(out)
        statuses[status] = statuses.get(status, 0) + 1
        # a damaged copy is never "complete"; INCOMPLETE only when cut at a record boundary
        assert status in ('DAMAGED', 'INCOMPLETE'), (label, out)
        if status == 'DAMAGED':  # refused in one line naming the file and the first problem
            assert code == 1 and 'DAMAGED' in err and '--allow-damaged' in err, (label, err)
            (line,) = err.splitlines()
            assert line.startswith(f'selfstab replay: error: {path} is DAMAGED ('), (label, line)
        else:
            assert label.startswith('truncate') and code == 0, (label, out)
        log = open_log(path)  # the library path reads what is readable, without raising
        assert sum(1 for _ in log.messages()) <= log.report.messages
    assert statuses.get('DAMAGED', 0) >= 70, statuses


def _patched(tmp_path: Path, name: str, data: bytes, old: bytes, new: bytes) -> Path:
    assert data.count(old) >= 1
    path = tmp_path / name
    path.write_bytes(data.replace(old, new, 1))
    return path


def test_each_kind_of_damage_is_named(tmp_path: Path) -> None:
    data = _base(tmp_path / 'base.mcap', 'none')
    starts = record_starts(data)
    chunk = next(s for s in starts if data[s] == Opcode.CHUNK)
    # a Chunk whose opcode byte is zeroed: no longer skipped as an unknown record silently
    b = bytearray(data)
    b[chunk] = 0
    (tmp_path / 'op.mcap').write_bytes(bytes(b))
    r = Recording(tmp_path / 'op.mcap').report
    assert r.status == 'DAMAGED' and r.messages < 206 * 2 + 21
    text = '\n'.join(r.problems)
    assert f'op.mcap: byte {chunk}: opcode 0x00 record: unknown record type' in text
    assert 'Statistics says 433 messages' in text and 'data section CRC mismatch' in text
    # one flipped bit in a channel metadata key: the lost type hash is damage
    r = Recording(_patched(tmp_path, 'key.mcap', data, b'topic_type_hash',
                           b'topic_type_hasj')).report
    assert any("metadata key 'topic_type_hasj' is a damaged 'topic_type_hash'" in p
               for p in r.problems)
    assert any('no topic_type_hash' in p for p in r.problems)
    # a Schema name that is not UTF-8 anymore: one line, no UnicodeDecodeError escaping
    r = Recording(_patched(tmp_path, 'name.mcap', data, b'std_msgs/msg/Int32',
                           b'std_msgs/msg/\xffnt32')).report
    assert any('Schema record unreadable, skipped: UnicodeDecodeError' in p for p in r.problems)
    # an unordered chunk: its messages outside the time range it claims
    b = bytearray(data)
    start_field = chunk + 9  # message_start_time is the chunk's first field
    b[start_field:start_field + 8] = (T0 + 10**9).to_bytes(8, 'little')
    (tmp_path / 'order.mcap').write_bytes(bytes(b))
    r = Recording(tmp_path / 'order.mcap').report
    assert any('unordered log' in p for p in r.problems)
    # not MCAP: the one fatal error names file and byte
    (tmp_path / 'x.mcap').write_bytes(b'PK\x03\x04' + data[4:])
    with pytest.raises(CorruptRecordingError, match=r'x\.mcap: byte 0: not an MCAP file'):
        Recording(tmp_path / 'x.mcap')


def test_allow_damaged_reads_what_is_readable(tmp_path: Path, capsys: object) -> None:
    data = _base(tmp_path / 'base.mcap', 'none')
    path = _patched(tmp_path, 'key.mcap', data, b'topic_type_hash', b'topic_type_hasj')
    assert replay_main([str(path), '--info']) == 1  # a damaged log: the verdict
    assert replay_main([str(path), '--info', '--allow-damaged']) == 0
    out, err = capsys.readouterr()  # type: ignore[attr-defined]
    assert 'DAMAGED' in out and 'Damage:            key.mcap: byte' in out
    assert 'allow-damaged' in err


def test_what_if_refuses_a_damaged_log_unless_allowed(tmp_path: Path, capsys: object) -> None:
    """The issue: a zeroed Chunk opcode, and the what-if analysed 56 of 59 states, exit 0."""
    from selfstab_ros.testing.synthetic import grid_model, run_truth
    truth = run_truth(tmp_path / 'grid.mcap', seconds=4, rate=50, seed=3)
    model = grid_model(tmp_path / 'model.npz')
    data = bytearray(truth.path.read_bytes())
    chunk = next(s for s in record_starts(bytes(data)) if data[s] == Opcode.CHUNK)
    data[chunk] = 0
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    assert replay_main([str(bad), '--what-if', str(model)]) == 1  # refused: one line
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert len(err.strip().splitlines()) == 1
    assert 'DAMAGED' in err and f'bad.mcap: byte {chunk}: opcode 0x00 record' in err
    assert replay_main([str(bad), '--what-if', str(model), '--allow-damaged']) == 0
    assert replay_main([str(truth.path), '--what-if', str(model)]) == 0
