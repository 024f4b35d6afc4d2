"""When each recorded message is due: the player's clock, with rate, pause, resume and step.

Pure (no rclpy, no real clock): every method takes ``now`` (seconds of a monotonic clock), so the
timing rules are tested without sleeping. Playing, a message logged at ``t`` is due at
``anchor_wall + (t - anchor_log) / rate``; pausing freezes the log time, resuming re-anchors at
the frozen log time, and a step while paused releases the next message at once and moves the
frozen log time to it (like ``ros2 bag play``'s ``play_next``). ``/clock`` shows the log time,
but never past the message the player is about to publish (:meth:`PlaybackClock.clock_time`).
"""
from __future__ import annotations

from dataclasses import dataclass

from selfstab_ros.core.errors import ConfigError


@dataclass
class PlaybackClock:
    """Maps log time (ns) to due times (s) at ``rate``; see the module docstring."""

    rate: float
    anchor_log: int
    anchor_wall: float
    paused: bool = False
    steps: int = 0

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ConfigError(f'rate must be > 0, got {self.rate}')

    @classmethod
    def start(cls, first_log: int, now: float, *, rate: float = 1.0,
              paused: bool = False) -> PlaybackClock:
        """A clock whose log time ``first_log`` is ``now`` (paused there if ``paused``)."""
        return cls(rate, first_log, now, paused)

    def log_time(self, now: float) -> int:
        """The playback's log time at ``now`` (frozen while paused)."""
        if self.paused:
            return self.anchor_log
        return self.anchor_log + int((now - self.anchor_wall) * self.rate * 1e9)

    def clock_time(self, now: float, next_log: int) -> int:
        """The log time ``/clock`` shows at ``now`` while the message at ``next_log`` is due.

        The playback's log time, except when the player is late (a stall, or a rate faster than
        it publishes): then it holds at that message, so a subscriber never sees a time whose
        messages it has not been sent, and the clock never runs past the recording's end.
        """
        return min(self.log_time(now), next_log)

    def due(self, log_time: int) -> float | None:
        """When a message logged at ``log_time`` is due; None while paused."""
        if self.paused:
            return None
        return self.anchor_wall + (log_time - self.anchor_log) / 1e9 / self.rate

    def pause(self, now: float) -> bool:
        """Pause at ``now``; return whether the state changed."""
        if self.paused:
            return False
        self.anchor_log = self.log_time(now)
        self.anchor_wall = now
        self.paused = True
        return True

    def resume(self, now: float) -> bool:
        """Resume at ``now`` from the frozen log time; return whether the state changed."""
        if not self.paused:
            return False
        self.anchor_wall = now
        self.paused = False
        return True

    def request_step(self) -> bool:
        """Ask for the next message now (only while paused); return whether it was granted."""
        if not self.paused:
            return False
        self.steps += 1
        return True

    def take_step(self, log_time: int) -> bool:
        """Consume a granted step for a message logged at ``log_time``; False if none pending."""
        if not self.paused or self.steps <= 0:
            return False
        self.steps -= 1
        self.anchor_log = max(self.anchor_log, log_time)
        return True

    def set_rate(self, rate: float, now: float) -> None:
        """Change the rate at ``now`` without a jump in log time.

        Raises:
            ConfigError: ``rate`` is not positive.

        """
        if not rate > 0:
            raise ConfigError(f'rate must be > 0, got {rate}')
        self.anchor_log = self.log_time(now)
        self.anchor_wall = now
        self.rate = rate
