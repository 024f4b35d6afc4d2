"""What a ``bench fleet`` run reports: its points, as a table, a CSV file and a figure."""
from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

#: a period is missed when the cmd came later than this after its state, or never
PERIOD_LIMIT_MS = 20.0


@dataclass(frozen=True)
class Point:
    """One measured (mode, N)."""

    mode: str
    robots: int
    rate_hz: float
    seconds: float
    sent: int
    answered: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    missed_share: float
    cpu_per_robot_pct: float
    cpu_total_pct: float
    generator_shards: int
    generator_cpu_pct: float
    generator_late_share: float
    load_1min: float
    #: CPU of the processes under test per state answered, in us: what a state costs, which
    #: (unlike CPU per robot) stays meaningful when the machine is overloaded
    cpu_us_per_state: float = math.nan



def table(points: Sequence[Point]) -> str:
    """Return the markdown table of the points."""
    lines = ['| mode | N | p50 ms | p99 ms | max ms | missed | CPU/robot % | CPU total % | '
             'CPU us/state | shards | generator CPU % | generator late | sent/answered | load |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for p in points:
        lines.append(f'| {p.mode} | {p.robots} | {p.p50_ms:.2f} | {p.p99_ms:.2f} | '
                     f'{p.max_ms:.1f} | {100 * p.missed_share:.2f}% | {p.cpu_per_robot_pct:.2f} | '
                     f'{p.cpu_total_pct:.0f} | {p.cpu_us_per_state:.0f} | {p.generator_shards} | '
                     f'{p.generator_cpu_pct:.0f} | '
                     f'{100 * p.generator_late_share:.2f}% | {p.sent}/{p.answered} | '
                     f'{p.load_1min:.1f} |')
    return '\n'.join(lines)


def write_csv(points: Sequence[Point], path: Path) -> None:
    """Write the points as CSV (one row per mode and N)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow([fl.name for fl in fields(Point)])
        for p in points:
            writer.writerow(list(asdict(p).values()))


def read_csv(path: Path) -> list[Point]:
    """Read points back from :func:`write_csv`'s file."""
    kinds = {fl.name: fl.type for fl in fields(Point)}
    with open(path, newline='', encoding='utf-8') as f:
        return [Point(**{k: (v if kinds[k] == 'str' else int(v) if kinds[k] == 'int'
                             else float(v)) for k, v in row.items()})
                for row in csv.DictReader(f)]


def plot(points: Sequence[Point], path: Path) -> None:
    """Draw p99 latency, missed periods and CPU per robot against N for each mode.

    A point where most periods were missed is drawn as an x: the processes under test could
    not keep up, so their CPU is what the machine gave them, not what the load needed.
    """
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    panels = (('p99_ms', 'p99 state-to-cmd latency (ms)', PERIOD_LIMIT_MS),
              ('missed_share', 'missed periods (share)', 0.001),
              ('cpu_per_robot_pct', 'CPU per robot (% of a core)', 0.5))
    for ax, (key, label, goal) in zip(axes, panels):
        for mode in dict.fromkeys(p.mode for p in points):  # in the order measured
            rows = sorted((p for p in points if p.mode == mode), key=lambda p: p.robots)
            xs = [p.robots for p in rows]
            ys = [max(getattr(p, key), 1e-5) for p in rows]
            line, = ax.plot(xs, ys, marker='o', label=mode)
            over = [(x, y) for x, y, p in zip(xs, ys, rows) if p.missed_share > 0.5]
            if over:
                ax.plot(*zip(*over), linestyle='none', marker='x', markersize=11,
                        color='black')
        ax.axhline(goal, color='grey', linestyle='--', linewidth=1, label='goal')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('robots (N)')
        ax.set_title(label, fontsize=10)
        ax.grid(True, which='both', alpha=0.3)
    axes[0].legend(fontsize=8)
    rate = points[0].rate_hz if points else 50.0
    fig.suptitle(f'supervisors at {rate:g} Hz each on {os.cpu_count()} shared cores: fleet '
                 'process(es) vs one process per robot (x: overloaded; 0 drawn at 1e-5)',
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
