"""Following the demo's runs from a node of its own: reports, states, the supervisors' state.

:class:`Watch` subscribes to every run's ``episodes``, ``perturbations``,
``supervisor_events`` and ``state`` (and, for a step-by-step comparison, ``cmd``) before the
runs start; :func:`run_world` spins it until every run reported its episodes, printing progress
and stopping early when a node process exits.
"""
from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sim_bridge.graph import Run


class Watch:
    """The demo's own node: subscribes to every run's reports."""

    def __init__(self, runs: Sequence[Run], *, steps: bool = False) -> None:
        """Create the node and its subscriptions (before the runs start).

        ``steps``: also log every state and cmd with its source timestamp (``Run.state_log``,
        ``Run.cmd_log``), to compare a run step by step.
        """
        import json

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, Int32, String

        rclpy.init()
        self.node = Node('selfstab_demo')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        def add(target: list[dict[str, Any]], topic: str) -> None:
            self.node.create_subscription(
                String, topic, lambda m, t=target: t.append(json.loads(m.data)), qos)

        for run in runs:
            add(run.results, f'/{run.namespace}/episodes')
            add(run.perturbations, f'/{run.namespace}/perturbations')
            add(run.events, f'/{run.namespace}/supervisor_events')

            def count(msg: Any, info: Any, r: Run = run) -> None:
                r.states += 1
                if steps:
                    r.state_log.append((_source_ns(info), list(msg.data)))
            self.node.create_subscription(Float64MultiArray, f'/{run.namespace}/state', count,
                                          qos)
            if steps:
                def cmd(msg: Any, info: Any, r: Run = run) -> None:
                    r.cmd_log.append((_source_ns(info), int(msg.data)))
                self.node.create_subscription(Int32, f'/{run.namespace}/cmd', cmd, qos)

    def wait_active(self, runs: Sequence[Run], timeout: float) -> list[Run]:
        """Wait until every run's supervisor is in the lifecycle state active.

        Returns the runs whose supervisor did not get there in time. Starting the bridges only
        then keeps a run deterministic: no early state meets an unconfigured supervisor.
        """
        from lifecycle_msgs.srv import GetState

        from selfstab_ros.ros.call import await_answer

        def spin_once() -> None:
            self.executor.spin_once(timeout_sec=0.02)

        deadline = time.monotonic() + timeout
        late = []
        for run in runs:  # one after the other: each had the whole start-up to get there
            client = self.node.create_client(GetState, f'/{run.namespace}/supervisor/get_state')
            active = False
            while not active and time.monotonic() < deadline:
                if client.service_is_ready():
                    # an answer lost right after discovery is asked for again (tools/call.py)
                    answer = await_answer(client, GetState.Request(), spin_once, deadline)
                    active = answer is not None and answer.current_state.label == 'active'
                if not active:
                    self.spin(0.1)
            self.node.destroy_client(client)
            if not active:
                late.append(run)
        return late

    def wait_recording(self, runs: Sequence[Run], topics: Sequence[str],
                       timeout: float) -> list[Run]:
        """Wait until each recorded run's recorder subscribes to ``topics`` (graph names).

        Returns the recorded runs whose recorder did not get there in time. A recorder whose
        ``cmd`` subscription appears after the first state would miss the supervisor's first
        answers; the bridges start only once every recorder's subscriptions are in the graph.
        """
        from rclpy.node import NodeNameNonExistentError

        deadline = time.monotonic() + timeout
        late = []
        for run in (r for r in runs if r.recorded):
            ns = f'/{run.namespace}'
            want = {f'{ns}/{t}' for t in topics}
            while time.monotonic() < deadline:
                try:
                    have = {name for name, _ in
                            self.node.get_subscriber_names_and_types_by_node('recorder', ns)}
                except NodeNameNonExistentError:  # not in the graph yet
                    have = set()
                if want <= have:
                    break
                self.spin(0.1)
            else:
                late.append(run)
        return late

    def spin(self, seconds: float) -> None:
        """Process callbacks for a while."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        """Destroy the node."""
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown()


def _source_ns(info: Any) -> int:
    """The source timestamp of a received message (rclpy's MessageInfo)."""
    return int(info.get('source_timestamp', 0)) if isinstance(info, dict) else 0


def run_world(runs: list[Run], watch: Watch, timeout: float) -> bool:
    """Wait for every run's episodes, printing progress; return whether all finished."""
    deadline = time.monotonic() + timeout
    while not all(r.done for r in runs):
        watch.spin(0.2)
        for run in runs:
            if run.done and not run.finished:
                run.finished = time.monotonic()
            step = max(1, run.episodes // 5)
            if len(run.results) >= run.reported + step or (run.done and run.reported <
                                                          run.episodes):
                run.reported = len(run.results)
                scores = [r['score'] for r in run.results]
                print(f'  [{run.label:16}] {len(run.results):4d}/{run.episodes} episodes, '
                      f'{run.states:6d} states, mean score {statistics.fmean(scores):8.1f}, '
                      f'{time.monotonic() - run.started:5.1f} s', flush=True)
            dead = [p for p in run.procs if p.poll() is not None]
            if dead:
                print(f'  [{run.label}] a process exited early (code {dead[0].returncode}); '
                      f'its log {dead[0].log}:', flush=True)  # type: ignore[attr-defined]
                print(Path(dead[0].log).read_text(errors='replace')[-2000:])  # type: ignore
                return False
        if time.monotonic() > deadline:
            print(f'  timed out after {timeout:.0f} s', flush=True)
            return False
    watch.spin(0.5)  # the last perturbation and supervisor reports
    return True
