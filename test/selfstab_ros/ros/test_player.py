"""``selfstab replay`` end to end with real rclpy subscribers in this process.

Log-time order across topics of a file written topic by topic, a loss-free burst, remapping,
start paused with the play_next / resume services, start offset, duration, loops and /clock.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.writer import McapWriter, WriterConfig

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
RELIABLE = dump_offered_qos([QosProfile('keep_last', 1000)])
N = 400  # per topic, 2 ms apart
BURST = 3000


def _foreign_order_file(path: Path) -> Path:
    """Topic by topic, like the foreign file of the issue, plus a burst at one log time."""
    w = McapWriter(path, WriterConfig(chunk_size=8192, flush_interval=0))
    a = w.add_topic('/pa', 'std_msgs/msg/Int32', offered_qos_profiles=RELIABLE)
    b = w.add_topic('/pb', 'std_msgs/msg/Int32', offered_qos_profiles=RELIABLE)
    burst = w.add_topic('/pburst', 'std_msgs/msg/Int32', offered_qos_profiles=RELIABLE)
    for i in range(N):
        w.write(a, serialize_message(Int32(data=2 * i)), T0 + 2 * i * MS, T0)
    for i in range(N):
        w.write(b, serialize_message(Int32(data=2 * i + 1)), T0 + (2 * i + 1) * MS, T0)
    for i in range(BURST):
        w.write(burst, serialize_message(Int32(data=i)), T0 + 400 * MS, T0)
    w.close()
    return path


class Listener:
    """Subscribers and service clients on a private context."""

    def __init__(self, name: str) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = Node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.got: dict[str, list[tuple[float, int]]] = {}
        self.caller: Any = None

    def listen(self, topic: str, depth: int = 1000) -> None:
        store = self.got.setdefault(topic, [])
        self.node.create_subscription(Int32, topic, lambda m: store.append(
            (time.perf_counter(), m.data)), QoSProfile(depth=depth))

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.005)
        return cond()

    def call(self, service: str, timeout: float = 60.0) -> Any:
        # ServiceCaller settles after discovery and resends a query whose answer was lost;
        # play_next and resume change the player, so they are sent once
        from selfstab_ros.ros.call import ServiceCaller
        if self.caller is None:
            self.caller = ServiceCaller()
        return self.caller.call(Trigger, service, Trigger.Request(), timeout,
                                retry=service.endswith('/is_paused'))

    def close(self) -> None:
        if self.caller is not None:
            self.caller.close()
        self.node.destroy_node()
        self.ex.shutdown()
        rclpy.try_shutdown(context=self.ctx)


def _replay(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, '-m', 'selfstab_ros.cli', 'replay', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))


def _finish(proc: subprocess.Popen[str], listener: Listener,
            expect: dict[str, int]) -> tuple[str, str]:
    """Wait for the player to exit, then for ``expect`` messages per topic to be taken.

    The player exits once every message is acknowledged, i.e. in the subscriber's queue; on a
    loaded machine this process may need seconds more to run their callbacks.
    """
    listener.spin_until(lambda: proc.poll() is not None, 60)
    listener.spin_until(lambda: all(len(listener.got[t]) >= n for t, n in expect.items()), 30)
    listener.spin_until(lambda: False, 0.1)  # anything beyond what was expected
    try:
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    return out, err


def test_log_time_order_burst_remap_pause_step_resume(tmp_path: Path) -> None:
    path = _foreign_order_file(tmp_path / 'foreign.mcap')
    lis = Listener('player_listener')
    try:
        lis.listen('/pa')
        lis.listen('/remapped_b')
        lis.listen('/pburst', depth=5000)  # its own queue holds a burst it cannot keep up with
        proc = _replay(str(path), '--start-paused', '--wait-for-subscribers', '20',
                       '--ros-args', '-r', '/pb:=/remapped_b', '-r', '__node:=player24')
        try:
            # paused: nothing flows until play_next releases exactly the first message
            assert lis.call('/player24/is_paused').success
            assert lis.call('/player24/play_next').success
            assert lis.spin_until(lambda: len(lis.got['/pa']) == 1, 30)
            lis.spin_until(lambda: False, 0.3)
            assert [d for _, d in lis.got['/pa']] == [0] and lis.got['/remapped_b'] == []
            assert lis.call('/player24/resume').success
            assert not lis.call('/player24/resume').success  # already playing
            out, _ = _finish(proc, lis, {'/pa': N, '/remapped_b': N, '/pburst': BURST})
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        lis.close()
    assert f'published {2 * N + BURST} messages' in out
    a, b = lis.got['/pa'], lis.got['/remapped_b']
    assert [d for _, d in a] == [2 * i for i in range(N)]
    assert [d for _, d in b] == [2 * i + 1 for i in range(N)]
    # interleaved in log time: /pb is not a burst after /pa (the issue: 3.8 s late on average).
    # Robust to stalls (which delay both topics alike): the median lag of each topic behind its
    # log time, compared between the topics. Only before the burst at 400 ms (publishing 3000
    # messages takes a while on a loaded machine) and after the first /pa message (stepped).
    a, b = [x for x in a[1:] if x[1] < 400], [x for x in b if x[1] < 400]
    lag_a = np.median([t - d * MS / 1e9 for t, d in a])
    lag_b = np.median([t - d * MS / 1e9 for t, d in b])
    assert abs(lag_b - lag_a) < 0.1, (lag_a, lag_b)
    # the burst of 3000 at one log time: the publisher (recorded depth 1000) drops none
    assert [d for _, d in lis.got['/pburst']] == list(range(BURST))


def test_offset_duration_loops_rate_and_clock(tmp_path: Path) -> None:
    path = tmp_path / 'ticks.mcap'
    w = McapWriter(path)
    tid = w.add_topic('/ticks', 'std_msgs/msg/Int32', offered_qos_profiles=RELIABLE)
    for i in range(100):
        w.write(tid, serialize_message(Int32(data=i)), T0 + i * 10 * MS, T0)
    w.close()
    lis = Listener('clock_listener')
    clock: list[int] = []
    try:
        lis.listen('/ticks')
        lis.node.create_subscription(Clock, '/clock', lambda m: clock.append(
            m.clock.sec * 10**9 + m.clock.nanosec), 100)
        # log seconds 0.2 .. 0.5 (messages 20..50), twice, at rate 2, /clock at 50 Hz
        proc = _replay(str(path), '--start-offset', '0.2', '--duration', '0.3', '--loops', '2',
                       '--rate', '2', '--clock', '50', '--wait-for-subscribers', '20')
        out, _ = _finish(proc, lis, {'/ticks': 2 * 31})
    finally:
        lis.close()
    window = list(range(20, 51))
    assert [d for _, d in lis.got['/ticks']] == window + window
    assert 'in 2 loop(s)' in out
    # The pace from the player's own log times: /clock ticks every 20 ms of the player's wall
    # time, so at rate 2 it advances 40 ms of log time a tick (rate 1: 20 ms). The median tick
    # holds when some are late. Receive times cannot show a 5 ms pace here: a stall of either
    # process bunches the messages, and one of 90 ms covers half of a 150 ms loop.
    steps = np.diff(np.array(clock)) / MS
    steps = steps[steps > 0]  # the second loop starts over; a late tick at the end is clamped
    assert len(steps) >= 6 and 30 <= np.median(steps) <= 50, steps
    assert all(T0 + 200 * MS <= c <= T0 + 500 * MS for c in clock)
