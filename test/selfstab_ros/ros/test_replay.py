"""``selfstab replay``: republishing with the recorded timing, rate, topic selection, /clock."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32, String

from selfstab_ros.cli.replay import main as replay_main
from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.writer import McapWriter

T0 = 1_700_000_000_000_000_000
PERIOD = 0.05  # recorded at 20 Hz
N = 60  # 1.5 s of playing at rate 2: one stall of the player spoils only part of it


def recorded_file(path: Path) -> Path:
    w = McapWriter(path)
    qos = dump_offered_qos([QosProfile('keep_last', 10)])
    a = w.add_topic('/replay_int', 'std_msgs/msg/Int32', offered_qos_profiles=qos)
    b = w.add_topic('/replay_other', 'std_msgs/msg/String', offered_qos_profiles=qos)
    for k in range(N):
        t = T0 + int(k * PERIOD * 1e9)
        w.write(a, serialize_message(Int32(data=k)), t, t)
        w.write(b, serialize_message(String(data=f'{{"seq": {k}}}')), t + 1000, t + 1000)
    w.close()
    return path


def test_replay_timing_rate_selection_and_clock(tmp_path: Path, trend: Callable) -> None:
    path = recorded_file(tmp_path / 'play.mcap')
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('replay_listener', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    # The pace is read from each message's source timestamp (when the player published it),
    # not from when this process got round to its callback: a stall of the listener delays
    # the callbacks, not the player's publications.
    got: list[tuple[float, int]] = []
    other: list[str] = []
    clock: list[tuple[float, int]] = []

    def sent(info: dict) -> float:
        return info['source_timestamp'] / 1e9

    node.create_subscription(Int32, 'replay_int', lambda m, info: got.append(
        (sent(info), m.data)), QoSProfile(depth=100))
    node.create_subscription(String, 'replay_other', lambda m: other.append(m.data), 10)
    node.create_subscription(Clock, '/clock', lambda m, info: clock.append(
        (sent(info), m.clock.sec * 10**9 + m.clock.nanosec)), 100)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'selfstab_ros.cli', 'replay', str(path), '--rate', '2',
         '--topics', '/replay_int', '--clock', '50', '--wait-for-subscribers', '15'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        # Until the player has exited and what it published is here: it waits for each
        # reliable subscriber's acknowledgement before exiting, so all N are queued here by
        # then (acknowledged, not yet taken by the executor), and /clock ticked all along.
        end = time.monotonic() + 60
        while ((proc.poll() is None or len(got) < N or len(clock) < 15)
               and time.monotonic() < end):
            ex.spin_once(timeout_sec=0.01)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, err
    assert f'published {N} messages' in out
    assert [d for _, d in got] == list(range(N))
    assert other == []  # not selected
    # The pace. At rate 2 message k is due 0.025 k s after the first. The player publishes a
    # message when it is due, or at once when it is late: a stall of the player on a loaded
    # machine (CI once saw 0.32 s after the fourth message) sends the delayed messages together,
    # and the ones after are on time again. So every publication lies on or above the line
    # start + recorded / rate, never below it, and most lie on it whatever the stalls. A robust
    # slope does not survive a stall of a third of the run; this does. Rate 1 would put only
    # the first two or three messages on that line, rate 4 or an unpaced burst the last few.
    t = np.array([x for x, _ in got])
    recorded = np.arange(N) * PERIOD
    ahead = t - recorded / 2.0
    on_line = ahead - ahead.min() < 0.03
    assert on_line.mean() >= 1 / 3, (np.round(t - t[0], 3), out)
    # /clock carries the player's log time: it runs at twice the wall clock, forwards only,
    # within the recording (a late tick holds at the message the player is late for).
    ticks = np.array([v for _, v in clock])
    assert len(ticks) >= 15 and list(ticks) == sorted(ticks)
    assert T0 <= ticks[0] and ticks[-1] <= T0 + int((N - 1) * PERIOD * 1e9)
    # Its rate over the ticks of a player on time (a late one holds at a message's log time).
    free = ~np.isin(ticks, [T0 + int(k * PERIOD * 1e9) for k in range(N)])
    assert free.sum() >= 10, ticks
    sent_at = np.array([x for x, _ in clock])
    clock_rate = trend(sent_at[free], (ticks[free] - T0) / 1e9)
    assert 1.8 < clock_rate < 2.2, clock_rate


def test_a_late_player_never_runs_the_clock_past_the_recording(tmp_path: Path, ros) -> None:
    """At rate 10000 the messages are due 5 us apart, faster than rclpy publishes them: the
    player is late from the first messages to the last, its log time far past the message it
    publishes next (past the recording's end after about ten). /clock holds at that message."""
    from selfstab_ros.recording.reader import Recording
    from selfstab_ros.ros.player import Player, PlayOptions
    node = ros.add(Node('late_listener', context=ros.context))
    ticks: list[int] = []
    got: list[int] = []
    node.create_subscription(Int32, 'replay_int', lambda m: got.append(m.data),
                             QoSProfile(depth=100))
    node.create_subscription(Clock, '/clock', lambda m: ticks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(depth=1000))
    player = Player(Recording(recorded_file(tmp_path / 'late.mcap')), node, PlayOptions(
        rate=10_000.0, topics=('/replay_int',), clock_hz=10_000.0, wait_for_subscribers=15.0),
        ros.executor)
    ros.spin_until(lambda: player.clock_pub.get_subscription_count() > 0, what='/clock match')
    stats = player.play()
    assert stats.published == N and stats.max_lateness > 0
    while True:  # take all the player sent (it does not spin while it is late)
        n = len(ticks) + len(got)
        ros.executor.spin_once(timeout_sec=1.0)
        if len(ticks) + len(got) == n:
            break
    assert got == list(range(N))
    end = T0 + int((N - 1) * PERIOD * 1e9)
    assert ticks and max(ticks) <= end, (len(ticks), (max(ticks) - end) / 1e9)
    assert max(ticks) > T0 + int(N // 2 * PERIOD * 1e9)  # the clock ran, held at messages


def test_replay_cli_errors_are_clear(tmp_path: Path, capsys: object) -> None:
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'garbage')
    assert replay_main([str(bad), '--info']) == 2
    assert replay_main([str(tmp_path / 'none.mcap')]) == 2  # a missing file: input error
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert 'not an MCAP file' in err and 'does not exist' in err
    path = recorded_file(tmp_path / 'ok.mcap')
    assert replay_main([str(path), '--info']) == 0
    out = capsys.readouterr().out  # type: ignore[attr-defined]
    assert 'Status:            complete' in out and 'RIHS01_' in out
    assert f'Topic: /replay_int | Type: std_msgs/msg/Int32 | Count: {N} |' in out
