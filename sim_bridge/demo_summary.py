"""What ``selfstab demo`` prints at the end: each world side by side, and the recording.

:func:`summarize` computes the table of one world from the reports its two runs received over
the topics alone (``episodes``, ``perturbations``, ``supervisor_events``): perturbations,
recoveries, recovery time against the extent, episode scores. :func:`recording_summary`
describes the MCAP file the recorder wrote and whether it is whole.
"""
from __future__ import annotations

import math
import statistics
import time
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from selfstab_ros.core.excursions import Excursion
from selfstab_ros.core.excursions import summarize as summarize_excursions
from sim_bridge.graph import Run


def _all_excursions(run: Run) -> list[Excursion]:
    return [Excursion.from_dict(x) for r in run.results for x in r['excursions']]


def _pushed(run: Run) -> list[Excursion]:
    return [x for x in _all_excursions(run) if x.perturbed and x.extent > 0]


def _rate(xs: list[Excursion]) -> str:
    stats = summarize_excursions(x for x in xs if x.ended != 'superseded')
    if not stats.count:
        return 'n/a'
    return f'{stats.recovered}/{stats.count} ({100.0 * stats.recovered_share:.0f}%)'


def _scores(run: Run) -> str:
    s = [r['score'] for r in run.results]
    if not s:
        return 'n/a'
    std = statistics.pstdev(s) if len(s) > 1 else 0.0
    return f'{statistics.fmean(s):.1f} +- {std:.1f} [{min(s):.0f}, {max(s):.0f}]'


#: Why the supervisor stops before its first state: not active yet, or no state yet. Its one
#: start-up stop event goes out while the demo's subscriber may still be being discovered, so
#: the demo sees it or not; the summary counts only the stops once states flow.
STARTUP_STOP_REASONS = ('unconfigured', 'inactive: configured', 'no state received yet')


def running_stops(events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return the supervisor's stop events after its first state (not the start-up stop)."""
    return [e for e in events
            if e['kind'] == 'stop' and not str(e['reason']).startswith(STARTUP_STOP_REASONS)]


def summarize(world: str, ss: Run, rl: Run, describe: str) -> str:
    """Return the side-by-side summary of one world, from the reports the runs received."""
    lines = [f'== {world}: {describe}', f'{"":34}{"RL + SS":>31}{"RL only":>31}']

    def row(name: str, a: Any, b: Any) -> None:
        lines.append(f'{name:34}{str(a):>31}{str(b):>31}')

    row('episodes', len(ss.results), len(rl.results))
    row('score mean +- std [min, max]', _scores(ss), _scores(rl))
    outcomes = sorted(set(Counter(r['outcome'] for r in ss.results + rl.results)))
    for o in outcomes:
        row(f'  outcome {o}', sum(r['outcome'] == o for r in ss.results),
            sum(r['outcome'] == o for r in rl.results))
    row('perturbations', len(ss.perturbations), len(rl.perturbations))
    if world == 'maze':
        row('  into the unsafe ring', sum(p['legitimate'] and p['extent'] > 0
                                          for p in ss.perturbations),
            sum(p['legitimate'] and p['extent'] > 0 for p in rl.perturbations))
        row('  off the grid', sum(not p['legitimate'] for p in ss.perturbations),
            sum(not p['legitimate'] for p in rl.perturbations))
        row('recovered (excl. re-pushed)', _rate(_pushed(ss)), _rate(_pushed(rl)))
        def equal(run: Run) -> str:
            back = [x for x in _pushed(run) if x.recovered]
            return f'{sum(x.steps == x.extent for x in back)}/{len(back)}'
        row('recovery time == extent', equal(ss), equal(rl))
        lines.append('recovery time (steps) by extent, mean over recoveries (count):')
        by: dict[str, dict[int, list[int]]] = {'ss': defaultdict(list), 'rl': defaultdict(list)}
        for key, run in (('ss', ss), ('rl', rl)):
            for x in _pushed(run):
                if x.recovered:
                    by[key][int(x.extent)].append(x.steps)
        for extent in sorted(set(by['ss']) | set(by['rl'])):
            cells = []
            for key in ('ss', 'rl'):
                t = by[key].get(extent, [])
                cells.append(f'{statistics.fmean(t):.1f} ({len(t)})' if t else '-')
            row(f'  extent {extent}', *cells)
    else:
        row('excursions outside |x| <= lambda', len(_all_excursions(ss)),
            len(_all_excursions(rl)))
        row('  back inside (excl. re-pushed)', _rate(_all_excursions(ss)),
            _rate(_all_excursions(rl)))

        def mean_back(run: Run) -> str:
            t = summarize_excursions(_all_excursions(run)).mean_recovery
            return '-' if math.isnan(t) else f'{t:.1f}'
        row('  mean steps outside, when back', mean_back(ss), mean_back(rl))
    ended = [e for e in ss.events if e['kind'] == 'ended']
    row('supervisor: recoveries ended', len(ended), '(disabled)')
    row('supervisor: nudges', sum(int(e.get('nudges') or 0) for e in ended), '(disabled)')
    row('supervisor: stops after 1st state', len(running_stops(ss.events)), '(disabled)')
    for run in (ss, rl):
        took = (run.finished or time.monotonic()) - run.started
        lines.append(f'{run.label}: {run.states} states in {took:.1f} s '
                     f'({run.states / max(took, 1e-9):.0f} steps/s over DDS, lock-step)')
    return '\n'.join(lines)


#: Topics every finished run carries messages on: a recording without one of them missed it.
ALWAYS_RECORDED = ('state', 'nominal_cmd', 'cmd', 'episodes')


def recording_summary(path: Path, namespace: str = '') -> tuple[str, bool]:
    """Describe the MCAP file the recorder wrote; return the text and whether it is whole.

    Whole: readable, complete, and with messages on every topic of :data:`ALWAYS_RECORDED`
    under ``namespace`` (a recorder that never heard a publisher is said so, not passed off).
    """
    try:
        from selfstab_ros.recording.reader import open_recording

        rec = open_recording(path)
        list(rec.messages())
        report = rec.report
        topics = ', '.join(f'{t} {n}' for t, n in sorted(report.per_topic.items()))
        text = (f'recorded {report.messages} messages to {path} '
                f'({"complete" if report.complete else "incomplete"}): {topics}')
        names = (f'/{namespace}/{t}' if namespace else t for t in ALWAYS_RECORDED)
        missing = [t for t in names if not report.per_topic.get(t)]
        if missing:
            text += (f'\nrecording: no message on {", ".join(missing)}: the recorder did not '
                     'hear their publishers (see its log)')
        return text, bool(report.complete) and not missing
    except Exception as exc:  # noqa: BLE001 -- a report, never a crash of the demo
        return f'recording {path}: not readable ({exc})', False
