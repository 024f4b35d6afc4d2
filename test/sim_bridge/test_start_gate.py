"""StartGate: when a lock-step bridge publishes its first state (pure, no rclpy)."""
from __future__ import annotations

from sim_bridge.start_gate import StartGate


def test_without_commands_it_starts_on_the_timer_after_the_delay():
    gate = StartGate(start_delay=0.5, start_on_cmd=1.0, lockstep=True)
    assert not gate.on_timer(0.0, ready=False)
    assert not gate.on_timer(1.0, ready=True)  # ready from now on
    assert not gate.on_timer(1.4, ready=True)
    assert gate.on_timer(1.5, ready=True)
    assert gate.started and not gate.started_on_cmd
    assert not gate.on_timer(1.6, ready=True) and not gate.on_cmd(1.7)  # once


def test_while_stops_come_the_first_state_follows_one():
    gate = StartGate(start_delay=0.5, start_on_cmd=1.0, lockstep=True)
    assert not gate.on_cmd(0.9)  # a supervisor's stop before anything is ready
    assert not gate.on_timer(1.0, ready=True)
    assert not gate.on_timer(1.5, ready=True)  # the delay is over, but stops come: wait
    assert not gate.on_timer(1.8, ready=True)
    assert gate.on_cmd(1.9)  # right after the next stop
    assert gate.started and gate.started_on_cmd


def test_it_waits_at_most_start_on_cmd_for_a_command():
    gate = StartGate(start_delay=0.5, start_on_cmd=1.0, lockstep=True)
    gate.on_cmd(1.2)
    assert not gate.on_timer(1.0, ready=True)
    assert not gate.on_timer(2.0, ready=True)  # a stop 0.8 s ago: wait for the next
    assert gate.on_timer(2.3, ready=True)  # none for 1.1 s: they stopped coming
    assert gate.started and not gate.started_on_cmd
    gate = StartGate(start_delay=0.5, start_on_cmd=1.0, lockstep=True)
    assert not gate.on_timer(0.0, ready=True)
    gate.on_cmd(0.45)
    assert not gate.on_timer(0.5, ready=True)
    assert not gate.on_timer(1.4, ready=True)  # a stop 0.95 s ago: still waiting for one
    assert gate.on_timer(1.5, ready=True)  # waited start_on_cmd past the delay: go anyway
    assert not gate.started_on_cmd


def test_off_or_without_lockstep_commands_do_not_matter():
    for gate in (StartGate(0.5, 0.0, lockstep=True), StartGate(0.5, 1.0, lockstep=False)):
        assert not gate.on_cmd(0.1)
        assert not gate.on_timer(0.2, ready=True)
        assert gate.on_timer(0.8, ready=True)
        assert not gate.started_on_cmd
