"""When a lock-step bridge publishes its first state: pure, no rclpy, shared by both bridges.

A bridge waits until its topics are matched (``ready``), then ``start_delay`` more. Then, in
lock step, one more rule: a supervisor publishes its stop command until it has a state. A stop
sent after the bridge's first state, but before the supervisor took that state, would step the
world as the state's answer. Every later command would then answer the state before its own.
So while commands come before the first state, the first state goes out right after one, a
whole watchdog period before the next (``start_on_cmd`` bounds the wait; 0 turns it off).
"""
from __future__ import annotations

__all__ = ['StartGate']


class StartGate:
    """Decides, from the bridge's timer and its commands, when its first state goes out."""

    def __init__(self, start_delay: float, start_on_cmd: float, lockstep: bool) -> None:
        """Wait ``start_delay`` s after ready; in lock step, then follow a command.

        At most ``start_on_cmd`` s more, and only while commands come.
        """
        self.start_delay = float(start_delay)
        self.start_on_cmd = float(start_on_cmd) if lockstep else 0.0
        self.started = False
        self.started_on_cmd = False  # the first state followed a command
        self._ready_since: float | None = None
        self._last_cmd: float | None = None
        self._pending = False

    def on_timer(self, now: float, ready: bool) -> bool:
        """Return whether to publish the first state now (called on the bridge's timer)."""
        if self.started:
            return False
        if self._ready_since is None and ready:
            self._ready_since = now
        if self._ready_since is None or now - self._ready_since < self.start_delay:
            return False
        waited = now - self._ready_since - self.start_delay
        flowing = self._last_cmd is not None and now - self._last_cmd < self.start_on_cmd
        self._pending = flowing and waited < self.start_on_cmd
        return self._start(on_cmd=False) if not self._pending else False

    def on_cmd(self, now: float) -> bool:
        """Return whether to publish the first state now (called for a command before it)."""
        if self.started:
            return False
        self._last_cmd = now
        return self._start(on_cmd=True) if self._pending else False

    def _start(self, *, on_cmd: bool) -> bool:
        self.started = True
        self.started_on_cmd = on_cmd
        self._pending = False
        return True
