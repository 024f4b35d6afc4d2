"""``selfstab bench fleet``: N robots at 50 Hz, one fleet process against one process per robot.

For each N the same run measures, one after the other on the same machine:

* ``fleet``: one ``fleet`` process hosting N supervisors (``fleet_executor``, default events)
  on their defaults, so on the fast path (raw CDR in, pre-serialized cmd out);
* ``fleet_msg``: the same with ``fast_path: disabled`` (the message path: rclpy message objects);
* ``fleet_be``: the same with ``best_effort`` state and cmd topics (``qos.state.reliability``,
  ``qos.cmd.reliability``), and the load generator's cmd subscriptions best effort to match:
  what the QoS docs/fleet.md advises at control rate costs against the reliable default;
* ``fleets``: the N robots split over ``--fleet-processes`` fleet processes (default: one per
  core), so the supervision of many robots can use every core;
* ``processes``: N supervisor processes (``python -m selfstab_ros.ros.supervisor_node``), up to
  ``--max-processes``;
* ``relay``: one process of N bare relays (subscribe state, publish a preallocated Int32) on
  the EventsExecutor: what DDS and the load generator alone cost, the floor of the others;
* ``relay_raw``: ``relay`` on serialized bytes in and out (no message objects), the floor of a
  fast-path supervisor;
* ``fleet_bare``: the ``fleet`` process with every robot's state answered by relaying the bytes
  of its latest nominal, and its watchdog tick doing nothing: N supervisor nodes with their
  topics, services, timers and diagnostics, without the decision. With ``relay_raw`` and
  ``fleet`` it splits the fleet's cost per state into the DDS and executor floor, hosting the
  nodes, and the supervision itself (docs/fleet.md).

Every robot runs ``trigger: state`` on the grid model (one cmd per state). The load generator
is sharded over processes (``--robots-per-shard``); each shard publishes its robots' states
on an absolute 50 Hz schedule (shards phase-shifted), in one thread with its own EventsExecutor,
and times each cmd against its state (the i-th cmd of a robot answers its i-th state; warm-up
cmds carry another value). It reports its own capacity: the share of states it published
more than 2 ms behind schedule, and its CPU. Latency is state publish to cmd arrival; a period
is missed when the cmd came more than 20 ms after its state, or never. CPU per robot is the
process CPU time of the processes under test over the measured window, per robot, in % of a
core (from /proc). Results: a table, ``--csv`` and ``--png`` (the cost curve against N).
With ``--profile DIR`` each fleet process is sampled by py-spy during its measured window
(``DIR/<mode>_<N>.txt``, its summary printed). DDS stays on loopback in a ROS domain of its
own (``SELFSTAB_BENCH_DOMAIN_ID``, else ``SELFSTAB_TEST_DOMAIN_ID``, else one from the
process id).

The parts: :mod:`~selfstab_ros.benchmarks.fleet_processes` (the processes under test),
:mod:`~selfstab_ros.benchmarks.fleet_load` (the load generator, one point),
:mod:`~selfstab_ros.benchmarks.fleet_report` (table, CSV, figure) and
:mod:`~selfstab_ros.benchmarks.fleet_profile` (``--profile``).
"""
from __future__ import annotations

import math
import os
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from selfstab_ros.benchmarks import reference_loop_us
from selfstab_ros.benchmarks.fleet_load import Load, measure_point
from selfstab_ros.benchmarks.fleet_profile import PROFILED, profile_summary
from selfstab_ros.benchmarks.fleet_report import Point, plot, read_csv, table, write_csv

__all__ = ['DEFAULT_MODES', 'MODES', 'Options', 'Point', 'Report', 'plot', 'read_csv', 'run',
           'table', 'write_csv']

MODES = ('fleet', 'fleet_msg', 'fleets', 'processes', 'relay', 'relay_raw', 'fleet_bare',
         'fleet_be')
#: what a run measures unless told (``relay_raw`` and ``fleet_bare`` split the fleet's cost,
#: ``fleet_be`` prices the QoS; module docstring)
DEFAULT_MODES = MODES[:5]


def _isolate_network() -> None:
    """Keep DDS discovery on loopback in the benchmark's domain (before rclpy.init).

    :data:`selfstab_ros.ros.network.BENCH_DOMAIN_ENV`: ``SELFSTAB_BENCH_DOMAIN_ID``, else the
    test suite's ``SELFSTAB_TEST_DOMAIN_ID`` (so a benchmark run by the tests stays in the
    tester's domain), else ``ROS_DOMAIN_ID``, else one from the process id.
    """
    from selfstab_ros.ros.network import BENCH_DOMAIN_ENV, confine
    confine(env=BENCH_DOMAIN_ENV)


@dataclass(frozen=True)
class Options:
    """What to measure: fleet sizes N and modes, the rate and seconds per point, the processes."""

    robots: tuple[int, ...] = (1, 10, 50, 100, 200)
    modes: tuple[str, ...] = DEFAULT_MODES
    #: states per second per robot
    rate: float = 50.0
    #: measured seconds per point
    seconds: float = 10.0
    #: largest N run as one process per robot (each costs a Python interpreter and an executor)
    max_processes: int = 10
    #: fleet processes of the fleets mode (default: one per core)
    fleet_processes: int = os.cpu_count() or 1
    #: robots per load-generator process
    robots_per_shard: int = 25
    #: executor of the processes under test: events or single_threaded
    executor: str = 'events'
    #: where py-spy profiles of the fleet processes go ('' for none)
    profile_dir: str = ''


@dataclass(frozen=True)
class Report:
    """The measured points and where they were measured."""

    points: tuple[Point, ...]
    rate: float
    seconds: float
    domain_id: str
    load: tuple[float, float, float]
    cores: int | None
    took_s: float
    #: the host's speed at the start and the end of the run (``reference_loop_us``)
    reference_us: tuple[float, float] = (math.nan, math.nan)

    def to_text(self) -> str:
        """Return the conditions of the run, then the table of the points."""
        load = self.load
        start, end = self.reference_us
        return (f'\n{self.rate:g} Hz per robot, {self.seconds:g} s per point, ROS_DOMAIN_ID '
                f'{self.domain_id}, discovery LOCALHOST; load average at the end '
                f'{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {self.cores} cores; the run took '
                f'{self.took_s:.0f} s; host speed: a reference Python loop (sum(range(1000))) '
                f'took {start:.1f} us at the start, {end:.1f} us at the end (a slow core shows '
                'there, a contended host may not: compare days by relay_raw)\n'
                + table(self.points))


def run(options: Options, echo: Callable[[str], None] | None = None) -> Report:
    """Measure every N and mode of ``options`` (DDS on loopback, a domain of its own).

    ``echo`` receives a line per point as soon as it is measured, skipped or failed; a point
    that fails (a timeout, a shard that did not get ready) is reported and left out.
    """
    say = echo or (lambda line: None)
    _isolate_network()
    from selfstab_ros.testing import maze_like_model
    points: list[Point] = []
    started = time.monotonic()
    reference_start = reference_loop_us()
    load = Load(options.rate, options.seconds, options.executor, options.fleet_processes,
                options.robots_per_shard, options.profile_dir)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        model = maze_like_model(tmp / 'grid.npz')
        for n in options.robots:
            for mode in options.modes:
                if mode == 'processes' and n > options.max_processes:
                    say(f'  processes N={n}: skipped (over --max-processes '
                        f'{options.max_processes})')
                    continue
                try:
                    point = measure_point(mode, n, load, model, tmp)
                except (RuntimeError, subprocess.TimeoutExpired, ValueError) as exc:
                    say(f'  {mode} N={n}: failed: {exc}')
                    continue
                points.append(point)
                say(f'  {mode} N={n}: p50 {point.p50_ms:.2f} ms, p99 {point.p99_ms:.2f} ms, '
                    f'missed {100 * point.missed_share:.2f}%, CPU/robot '
                    f'{point.cpu_per_robot_pct:.2f}%, CPU/state {point.cpu_us_per_state:.0f} '
                    f'us, generator late '
                    f'{100 * point.generator_late_share:.2f}%')
                profile = Path(options.profile_dir) / f'{mode}_{n}.txt'
                if options.profile_dir and mode in PROFILED and profile.is_file():
                    say(profile_summary(profile))
    return Report(tuple(points), options.rate, options.seconds, os.environ['ROS_DOMAIN_ID'],
                  os.getloadavg(), os.cpu_count(), time.monotonic() - started,
                  (reference_start, reference_loop_us()))
