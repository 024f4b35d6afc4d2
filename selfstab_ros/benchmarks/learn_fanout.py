"""``selfstab bench learn``: learning from many logs serially and on 1 and 2 Dask workers.

Writes ``--logs`` simulated drives of the onboarding example (``--steps`` control steps each)
to a temporary folder, then learns them: serially in this process (the baseline), and on a
LocalCluster of 1 and of 2 worker processes (127.0.0.1), each timed from submission to the
merged model (the cluster's start-up and the workers' first imports are reported apart).
Prints the times, the speed-ups, and whether every run gave the serial model exactly.
"""
from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from selfstab_ros import resources
from selfstab_ros.core.spec import load_spec
from selfstab_ros.offline.fanout import dask_client, learn_on
from selfstab_ros.offline.from_logs import LearnConfig, learn_logs
from selfstab_ros.testing.drives import write_drive_log

SPEC = str(resources.find('config/holonomic_spec.yaml'))
PARAMS = str(resources.find('config/supervisor_holonomic.yaml'))


def _warm_up(params_file: str, spec: str) -> None:
    """Learn a 5-step log in the worker: every import and decoder factory is then loaded."""
    with tempfile.TemporaryDirectory() as tmp:
        log = write_drive_log(Path(tmp) / 'warm.mcap', steps=5)
        learn_logs([log], params_file, load_spec(spec).build_model(),
                   LearnConfig('odom', 'cmd_vel_policy'))


def run_benchmark(logs: int = 24, steps: int = 3000, workers: Sequence[int] = (1, 2), *,
                  spec: str = SPEC, params_file: str = PARAMS,
                  say: Callable[[str], None] = print) -> bool:
    """Run it, each figure reported through ``say``; True if every run gave the serial model."""
    config = LearnConfig('odom', 'cmd_vel_policy')
    with tempfile.TemporaryDirectory(prefix='selfstab_bench_learn_') as tmp:
        t0 = time.perf_counter()
        files = [write_drive_log(Path(tmp) / f'drive{k:03d}.mcap', steps=steps, seed=k,
                                 shove_every=50) for k in range(logs)]
        size = sum(p.stat().st_size for p in files)
        say(f'{logs} logs x {steps} steps ({2 * steps} messages each, '
            f'{size / 1e6:.1f} MB) written in {time.perf_counter() - t0:.1f} s')
        start = load_spec(spec).build_model()
        _warm_up(params_file, spec)  # this process too: imports outside the timing
        t0 = time.perf_counter()
        serial, report = learn_logs(files, params_file, start, config)
        serial_s = time.perf_counter() - t0
        say(f'serial (this process): {serial_s:.2f} s, {report.learned} transitions '
            f'({report.learned / serial_s:.0f}/s)')
        rows = []
        same_all = True
        for n in workers:
            t0 = time.perf_counter()
            with dask_client(workers=n) as client:
                client.run(_warm_up, params_file, spec)  # imports: outside the timing
                startup = time.perf_counter() - t0
                t1 = time.perf_counter()
                model, _ = learn_on(client, files, params_file, start, config)
                elapsed = time.perf_counter() - t1
            same = (model.omega == serial.omega
                    and np.array_equal(model.visited.states, serial.visited.states))
            same_all &= same
            rows.append((n, startup, elapsed, same))
            say(f'dask, {n} worker(s): {elapsed:.2f} s (cluster start {startup:.1f} s), '
                f'speed-up vs serial {serial_s / elapsed:.2f}x, identical model: {same}')
        t0 = time.perf_counter()
        learn_logs(files, params_file, start, config)
        again = time.perf_counter() - t0
        say(f'serial again, after the Dask runs: {again:.2f} s (the spread of the two serial '
            'runs is the noise of this machine)')
        base = next((r for r in rows if r[0] == 1), None)
        if base is not None:
            for n, _, elapsed, _ in rows:
                if n > 1:
                    say(f'speed-up {n} workers vs 1 worker: {base[2] / elapsed:.2f}x')
    return same_all
