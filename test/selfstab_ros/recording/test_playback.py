"""The player's clock, pure: due times at a rate, pause, resume, step, rate changes."""
from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.playback import PlaybackClock

S = 10**9


def test_due_times_scale_with_rate_and_pause_freezes_log_time() -> None:
    c = PlaybackClock.start(100 * S, now=10.0, rate=2.0)
    assert c.due(100 * S) == 10.0 and c.due(102 * S) == 11.0
    assert c.log_time(10.5) == 101 * S
    assert c.pause(10.5) and not c.pause(10.6)
    assert c.due(102 * S) is None and c.log_time(99.0) == 101 * S
    assert c.resume(20.0) and not c.resume(20.1)
    assert c.due(102 * S) == 20.5  # one log second left at rate 2


def test_step_only_while_paused_and_moves_log_time() -> None:
    c = PlaybackClock.start(0, now=0.0, paused=True)
    assert not c.take_step(5 * S)  # nothing granted
    assert c.request_step() and c.take_step(5 * S) and not c.take_step(6 * S)
    assert c.log_time(100.0) == 5 * S
    c.resume(100.0)
    assert c.due(6 * S) == 101.0
    assert not c.request_step()  # playing: no step


def test_rate_change_and_bad_rates() -> None:
    c = PlaybackClock.start(0, now=0.0)
    c.set_rate(4.0, now=1.0)
    assert c.log_time(1.0) == S and c.due(3 * S) == 1.5
    with pytest.raises(ConfigError, match='rate'):
        c.set_rate(0.0, now=2.0)
    with pytest.raises(ConfigError, match='rate'):
        PlaybackClock.start(0, now=0.0, rate=-1.0)


@given(st.lists(st.tuples(st.sampled_from(['pause', 'resume', 'wait']),
                          st.floats(0.0, 5.0)), max_size=20),
       st.floats(0.1, 10.0))
def test_log_time_never_goes_back(ops: list[tuple[str, float]], rate: float) -> None:
    c = PlaybackClock.start(0, now=0.0, rate=rate)
    now, last = 0.0, 0
    for op, dt in ops:
        now += dt
        getattr(c, op, lambda _now: None)(now) if op != 'wait' else None
        t = c.log_time(now)
        assert t >= last
        last = t


def test_the_clock_holds_at_the_message_the_player_is_late_for() -> None:
    c = PlaybackClock.start(0, now=0.0, rate=2.0)
    assert c.clock_time(1.0, next_log=3 * S) == 2 * S  # on time: the log time
    assert c.clock_time(5.0, next_log=3 * S) == 3 * S  # late: held at the awaited message
    c.pause(1.0)
    assert c.clock_time(9.0, next_log=3 * S) == 2 * S  # paused: frozen
