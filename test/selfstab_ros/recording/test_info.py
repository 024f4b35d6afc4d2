"""``selfstab replay --info`` in the shape of ``ros2 bag info``, and the damage rule's lines."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from selfstab_ros.recording.bag import open_log
from selfstab_ros.recording.damage import DamagedLogError, check_damage, refusal
from selfstab_ros.recording.info import duration_text, info_text, size_text, time_text
from selfstab_ros.testing.synthetic import write_grid_run


@pytest.mark.parametrize('size, text', [(0, '0 B'), (1023, '1023 B'), (1024, '1.0 KiB'),
                                        (17_300, '16.9 KiB'), (5 * 2**20, '5.0 MiB'),
                                        (3 * 2**40, '3072.0 GiB')])
def test_sizes_as_ros2_bag_info_writes_them(size, text):
    assert size_text(size) == text


def test_times_are_local_dates_with_the_epoch_seconds_beside(monkeypatch):
    monkeypatch.setenv('TZ', 'UTC')
    time.tzset()
    try:
        assert time_text(1_700_000_000_000_000_001) == (
            'Nov 14 2023 22:13:20.000000001 (1700000000.000000001)')
        assert time_text(1_700_000_000_500_000_000).startswith('Nov 14 2023 22:13:20.5000')
    finally:
        monkeypatch.undo()
        time.tzset()
    assert duration_text(1_982_000_000) == '1.982000000s' and duration_text(7) == '0.000000007s'


def test_info_has_the_fields_of_ros2_bag_info_and_the_recorders(tmp_path: Path):
    path = write_grid_run(tmp_path / 'g.mcap', seconds=2)
    text = info_text(open_log(path))
    labels = [line.split(':', 1)[0] for line in text.splitlines() if not line.startswith(' ')]
    assert labels == ['Files', 'Bag size', 'Storage id', 'Duration', 'Start', 'End', 'Messages',
                      'Status', 'Topic information', 'Sequences']
    lines = text.splitlines()
    assert lines[0] == f'Files:             {path}'
    assert 'Duration:          2.982000000s' in lines  # the supervisor's config 1 s before
    assert 'Status:            complete' in lines
    start = next(x for x in lines if x.startswith('Start:'))
    assert start.endswith('(1699999999.000000000)') and ' 2023 ' in start
    topic = next(x for x in lines if 'Topic: /state ' in x)
    assert topic.split(' | ')[1:4] == ['Type: std_msgs/msg/Float64MultiArray', 'Count: 100',
                                       'Serialization Format: cdr']


def test_a_damaged_log_is_refused_in_one_line_unless_allowed(tmp_path: Path):
    problems = ['a.mcap: byte 10: bad record', 'a.mcap: byte 90: bad record']
    with pytest.raises(DamagedLogError) as err:
        check_damage('a.mcap', problems, allow=False)
    assert str(err.value) == refusal('a.mcap', problems) == (
        'a.mcap is DAMAGED (2 problem(s), the first: a.mcap: byte 10: bad record); '
        '--allow-damaged uses what is readable')
    check_damage('a.mcap', problems, allow=True)
    check_damage('a.mcap', [], allow=False)
