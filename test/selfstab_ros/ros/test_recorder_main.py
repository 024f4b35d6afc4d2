"""The recorder's main as the other nodes': exit 2 with one line on a bad value, 0 on Ctrl-C."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.node import Node

TIMEOUT = 30.0


def recorder(*params: str) -> list[str]:
    args = [sys.executable, '-m', 'selfstab_ros.ros.recorder', '--ros-args']
    for p in params:
        args += ['-p', p]
    return args


def test_a_bad_parameter_exits_2_with_one_line(tmp_path: Path) -> None:
    out = subprocess.run(recorder(f'output:={tmp_path / "a.mcap"}', 'compression:=gzip'),
                         capture_output=True, text=True, timeout=TIMEOUT, env=dict(os.environ))
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == ("recorder: compression must be one of ['zstd', 'lz4', "
                                  "'none'], got 'gzip'")
    assert not (tmp_path / 'a.mcap').exists()


def test_an_output_that_cannot_be_created_exits_2_with_one_line(tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('')
    out = subprocess.run(recorder(f'output:={blocker / "run.mcap"}'), capture_output=True,
                         text=True, timeout=TIMEOUT, env=dict(os.environ))
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('recorder: ') and 'run.mcap' in lines[0]


def test_ctrl_c_finishes_the_file_prints_the_summary_and_exits_0(tmp_path: Path, ros,
                                                                 wait_until) -> None:
    path = tmp_path / 'run.mcap'
    proc = subprocess.Popen(recorder(f'output:={path}', 'status_period:=0.0'),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    probe = ros.add(Node('recorder_probe', context=ros.context))
    try:
        # started: the file open (at construction) and the subscriptions made (after it)
        wait_until(lambda: proc.poll() is not None or (
            path.exists() and probe.count_subscribers('/supervisor_events') > 0), TIMEOUT,
            'the recorder')
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['files'] == [str(path)] and summary['dropped'] == 0


@pytest.mark.parametrize('delay', [0.01, 0.03])
def test_ctrl_c_while_starting_still_finishes_the_file_and_prints_the_summary(
        tmp_path: Path, delay: float, wait_until) -> None:
    # The file is open before the subscriptions and timers exist; a Ctrl-C in that window used
    # to end the process with exit 0, no summary and a file without its footer. (Earlier, while
    # the writer opens the file, the writer finishes it itself: test_writer_reader.py.)
    from selfstab_ros.recording.reader import Recording
    path = tmp_path / 'early.mcap'
    proc = subprocess.Popen(recorder(f'output:={path}', 'status_period:=0.0'),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        wait_until(lambda: path.exists() or proc.poll() is not None, TIMEOUT, 'the file',
                   poll=0.001)
        assert proc.poll() is None, proc.communicate()
        time.sleep(delay)  # the moment of the Ctrl-C after the file appeared: the case tested
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['files'] == [str(path)]
    assert Recording(path).report.complete
