"""The demo's word on its recording: a recorder that missed a topic fails the demo, said so."""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, Int32, String

from selfstab_ros.recording.writer import McapWriter, WriterConfig
from sim_bridge.demo_summary import recording_summary

T0 = 1_700_000_000_000_000_000


def _write(path: Path, topics: dict[str, tuple[str, bytes]]) -> Path:
    w = McapWriter(path, WriterConfig())
    for name, (typ, data) in topics.items():
        topic = w.add_topic(name, typ)
        for i in range(3):
            w.write(topic, data, T0 + i, T0 + i)
    w.close()
    return path


def _topics(*names: str) -> dict[str, tuple[str, bytes]]:
    kinds = {'state': ('std_msgs/msg/Float64MultiArray',
                       serialize_message(Float64MultiArray(data=[1.0, 2.0]))),
             'nominal_cmd': ('std_msgs/msg/Int32', serialize_message(Int32(data=1))),
             'cmd': ('std_msgs/msg/Int32', serialize_message(Int32(data=1))),
             'episodes': ('std_msgs/msg/String', serialize_message(String(data='{}')))}
    return {f'/ns/{n}': kinds[n] for n in names}


def test_a_recording_with_every_run_topic_is_whole(tmp_path):
    path = _write(tmp_path / 'a.mcap', _topics('state', 'nominal_cmd', 'cmd', 'episodes'))
    text, whole = recording_summary(path, 'ns')
    assert whole and text.startswith(f'recorded 12 messages to {path} (complete): ')
    assert 'no message on' not in text


def test_a_recording_that_missed_the_supervisor_says_so_and_is_not_whole(tmp_path):
    path = _write(tmp_path / 'b.mcap', _topics('state', 'nominal_cmd', 'episodes'))
    text, whole = recording_summary(path, 'ns')
    assert not whole
    assert 'recording: no message on /ns/cmd: the recorder did not hear' in text


def test_an_unreadable_recording_is_not_whole(tmp_path):
    path = tmp_path / 'c.mcap'
    path.write_bytes(b'\x89MCAP0\r\n' + b'\x00' * 40)
    text, whole = recording_summary(path, 'ns')
    assert not whole and (' not readable ' in text or 'incomplete' in text), text
