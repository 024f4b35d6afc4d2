"""``bench fleet --profile DIR``: py-spy samples of a fleet process during its measured window."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

#: the modes whose (first) process is profiled with ``--profile``
PROFILED = ('fleet', 'fleet_msg', 'fleets', 'fleet_be')


def start_profile(directory: str, mode: str, n: int, pid: int,
                  seconds: float) -> subprocess.Popen[bytes] | None:
    """Sample ``pid`` with py-spy for ``seconds`` into ``directory/<mode>_<n>.txt``.

    Nothing when ``directory`` is empty or the mode is not a fleet's. py-spy (``pip install
    py-spy``) samples the Python threads only, 100 times a second without stopping the
    process (``--nonblocking``), so time in C (DDS, rclpy's executor) shows as the innermost
    Python frame that called it.

    Raises:
        RuntimeError: when py-spy is not installed.

    """
    if not directory or mode not in PROFILED:
        return None
    exe = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
    if not Path(exe).is_file():
        raise RuntimeError('--profile needs py-spy: pip install py-spy')
    out = Path(directory) / f'{mode}_{n}.txt'
    out.parent.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([exe, 'record', '-p', str(pid), '-r', '100', '-d',
                             str(max(1, int(seconds))), '-f', 'raw', '--nonblocking', '-o',
                             str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def profile_summary(path: Path, top: int = 12) -> str:
    """Return the top functions of a py-spy raw profile: self and inclusive share of samples.

    Frames are named ``function (file)`` without line numbers, so a function's samples add up.
    """
    own: dict[str, int] = {}
    inside: dict[str, int] = {}
    total = 0
    for line in path.read_text(encoding='utf-8').splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        total += n
        frames = [_frame_name(f) for f in stack.split(';')]
        own[frames[-1]] = own.get(frames[-1], 0) + n
        for f in set(frames):
            inside[f] = inside.get(f, 0) + n
    if not total:
        return f'{path}: no samples'
    rows = [f'{path}: {total} samples; self % | inclusive % | function']
    for name, n in sorted(own.items(), key=lambda kv: -kv[1])[:top]:
        rows.append(f'  {100 * n / total:5.1f} | {100 * inside[name] / total:5.1f} | {name}')
    return '\n'.join(rows)


def _frame_name(frame: str) -> str:
    """``f (/a/b/pkg/mod.py:12)`` -> ``f (pkg/mod.py)``."""
    name, _, where = frame.partition(' (')
    where = where.rstrip(')').rsplit(':', 1)[0]
    parts = where.split('/')
    return f'{name} ({"/".join(parts[-2:])})' if where else name
