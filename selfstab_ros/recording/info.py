"""What ``selfstab replay --info`` prints: a log in the shape of ``ros2 bag info``.

Files, size, storage, duration, start and end as dates (local time, as ``ros2 bag info`` shows
them, with the nanoseconds since the epoch beside), the message count and one line per topic
with its type, count and serialization format; then what this package's recorder adds: whether
the files are complete, the sequence numbers of the topics that carry them, the recorder's own
summary, and for an unfinished or damaged log what was recovered and what was lost. Pure.
"""
from __future__ import annotations

import json
import time
from collections.abc import Iterable

from selfstab_ros.recording.bag import Log

__all__ = ['duration_text', 'info_text', 'recorder_line', 'size_text', 'time_text']

_WIDTH = 19  # ros2 bag info's label column


def size_text(size: int) -> str:
    """A byte count as ``ros2 bag info`` writes it: ``16.9 KiB``."""
    value = float(size)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if value < 1024 or unit == 'GiB':
            return f'{value:.0f} {unit}' if unit == 'B' else f'{value:.1f} {unit}'
        value /= 1024
    raise AssertionError('unreachable')


def time_text(ns: int) -> str:
    """A log time as a local date with nanoseconds, and the seconds since the epoch."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    date = time.strftime('%b %e %Y %H:%M:%S', time.localtime(seconds))
    return f'{date}.{nanos:09d} ({seconds}.{nanos:09d})'


def duration_text(ns: int) -> str:
    """A duration as ``ros2 bag info`` writes it: ``1.982000000s``."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    return f'{seconds}.{nanos:09d}s'


def recorder_line(status: str) -> str:
    """One line from the recorder's stored summary: drops and incompatible-QoS events."""
    try:
        s = json.loads(status)
        incompatible = {t['topic']: t.get('incompatible_qos', 0) for t in s.get('topics', [])
                        if t.get('incompatible_qos')}
        line = (f'received {s["received"]}, written {s["written"]}, dropped {s["dropped"]}, '
                f'incompatible QoS events {s.get("incompatible_qos", 0)}')
    except (ValueError, KeyError, TypeError, AttributeError):
        return f'unreadable status record {status[:80]!r}'
    if incompatible:
        line += ' (' + ', '.join(f'{k}: {v}' for k, v in sorted(incompatible.items())) + ')'
    return line


def _field(label: str, values: Iterable[str]) -> list[str]:
    out = []
    for i, value in enumerate(values):
        out.append(f'{(label + ":") if i == 0 else "":{_WIDTH}}{value}')
    return out or [f'{label + ":":{_WIDTH}}']


def _status(log: Log) -> str:
    report = log.report
    if report.damaged:
        return (f'DAMAGED ({len(report.problems)} problem(s), listed under Damage: what is read '
                'may be incomplete or wrong)')
    if not report.complete:
        return 'INCOMPLETE (a writer did not finish: selfstab reindex makes it whole)'
    return 'complete'


def info_text(log: Log) -> str:
    """Return what ``selfstab replay --info`` prints about ``log`` (see the module)."""
    report = log.report
    first, last = report.first_log_time, report.last_log_time
    lines = _field('Files', [str(p) for p in log.paths])
    if report.metadata_file is not None:
        lines += _field('Bag metadata', [str(report.metadata_file)])
    lines += _field('Bag size', [size_text(sum(f.size for f in report.files))])
    lines += _field('Storage id', ['mcap'])
    if first is not None and last is not None:
        lines += _field('Duration', [duration_text(last - first)])
        lines += _field('Start', [time_text(first)])
        lines += _field('End', [time_text(last)])
    lines += _field('Messages', [str(report.messages)])
    lines += _field('Status', [_status(log)])
    per_topic = report.per_topic
    topics = sorted(log.channels.values(), key=lambda c: c.topic)
    lines += _field('Topic information', [
        f'Topic: {ch.topic} | Type: {ch.type or "?"} | Count: {per_topic.get(ch.topic, 0)} | '
        f'Serialization Format: {ch.message_encoding} | Type Hash: '
        f'{ch.metadata.get("topic_type_hash", "") or "-"}' for ch in topics])
    sequences = sorted(log.sequence_summary().items())
    if sequences:
        lines += _field('Sequences', [
            f'{topic}: {lo}..{hi}, {n} messages, {hi - lo + 1 - n} missing inside that range'
            for topic, (lo, hi, n) in sequences])
    recorders = [f'{rec.path.name}: {recorder_line(rec.report.recorder_status)}'
                 for rec in log.recordings if rec.report.recorder_status]
    if recorders:
        lines += _field('Recorder', recorders)
    if report.problems:
        lines += _field('Damage', report.problems)
    notes = [w for w in report.warnings if w not in report.problems]
    if notes:
        lines += _field('Warnings', notes)
    if report.damaged or not report.complete:
        lines.append('What was recovered, file by file:')
        lines += ['  ' + line for f in report.files for line in f.describe().splitlines()]
    return '\n'.join(lines)
