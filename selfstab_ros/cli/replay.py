"""``selfstab replay``: the command line of :mod:`selfstab_ros.ros.replay`."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from selfstab_ros.commandline import FAILED, OK, USAGE, Parser, fail, seconds
from selfstab_ros.core import SelfStabError
from selfstab_ros.recording.bag import Log, open_log
from selfstab_ros.recording.errors import RecordingError
from selfstab_ros.ros import replay as tool

PROG = 'selfstab replay'


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not 0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text}')
    return value


def _parser() -> argparse.ArgumentParser:
    p = Parser(PROG, tool.__doc__, paragraphs=1)
    p.add_argument('file', help='MCAP file (with its split files), rosbag2 bag folder or its '
                   'metadata.yaml')
    p.add_argument('--info', action='store_true', help='print what the file holds and exit')
    p.add_argument('--allow-damaged', action='store_true',
                   help='use a log the reader reports damaged (what is readable); default: '
                   'refuse it, exit 1')
    g = p.add_argument_group('republishing')
    g.add_argument('--rate', type=_positive, default=1.0, help='playback rate factor')
    g.add_argument('--loop', action='store_true', help='repeat until interrupted')
    g.add_argument('--loops', type=_count, default=1, help='repeat this many times')
    g.add_argument('--topics', nargs='+', help='only these recorded topics (default: all)')
    g.add_argument('--clock', type=seconds, nargs='?', const=100.0, default=0.0, metavar='HZ',
                   help='publish /clock from the recorded time at HZ (100 when given without '
                   'HZ; default: 0, no /clock)')
    g.add_argument('--start-offset', type=seconds, default=0.0, metavar='S',
                   help='start S seconds (of log time) after the first message')
    g.add_argument('--duration', type=seconds, default=0.0, metavar='S',
                   help='play only S seconds of log time (0: to the end)')
    g.add_argument('--start-paused', action='store_true',
                   help='start paused; ~/resume, ~/toggle_paused or ~/play_next go on')
    g.add_argument('--wait-for-subscribers', type=seconds, default=0.0, metavar='S',
                   help='wait up to S seconds until every topic has a subscriber')
    g.add_argument('--delay', type=seconds, default=0.0, metavar='S',
                   help='sleep S seconds after creating publishers')
    g.add_argument('--ack-every', type=_count, default=0, metavar='N',
                   help='also wait for reliable subscribers to acknowledge every N messages '
                   '(bounds memory for a stalled subscriber; 0 off)')
    p.epilog = 'ROS arguments (remapping, node name) follow --ros-args, as for ros2 run.'
    p.add_argument('--what-if', action='store_true',
                   help='no republishing: the offline what-if, exactly selfstab whatif LOG with '
                   'the options that follow (see selfstab whatif --help; a model file right '
                   'after --what-if is taken as --model)')
    return p


def _damage_gate(log: Log, allow: bool) -> bool:
    """Print a damaged log's problems; return whether to go on (not damaged, or allowed)."""
    for line in tool.damage_lines(log, allow):
        print(f'{PROG}: {line}', file=sys.stderr)
    return allow or not log.report.damaged


def what_if_arguments(raw: list[str]) -> list[str]:
    """Return ``selfstab whatif``'s arguments for ``selfstab replay ... --what-if [MODEL] ...``."""
    at = raw.index('--what-if')
    rest = raw[:at] + raw[at + 1:]
    if at + 1 < len(raw) and not raw[at + 1].startswith('-'):
        rest = raw[:at] + raw[at + 2:] + ['--model', raw[at + 1]]
    return rest


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``selfstab replay``; return the exit code (docs/cli.md).

    0 ok; 1 a damaged log refused (unless ``--allow-damaged``); 2 a usage or input error: a
    bad option or value, a missing file, a file that is not a log. ``--what-if`` runs
    ``selfstab whatif`` (its options and exit codes).
    """
    raw = list(sys.argv[1:] if argv is None else argv)
    if '--what-if' in raw:
        from selfstab_ros.cli import whatif
        return whatif.main(what_if_arguments(raw), prog=f'{PROG} --what-if')
    ros_args: list[str] = []
    if '--ros-args' in raw:
        at = raw.index('--ros-args')
        raw, ros_args = raw[:at], raw[at:]
    a = _parser().parse_args(raw)
    try:
        log = open_log(a.file)
    except (RecordingError, SelfStabError, OSError) as exc:
        return fail(PROG, exc)
    if a.info:
        print(tool.describe(log))
        return OK if _damage_gate(log, a.allow_damaged) else FAILED
    if not _damage_gate(log, a.allow_damaged):
        return FAILED
    try:
        return _republish(a, log, ros_args)
    except (RecordingError, SelfStabError) as exc:
        return fail(PROG, exc, USAGE)


def _republish(a: argparse.Namespace, log: Log, ros_args: list[str]) -> int:
    from selfstab_ros.ros.player import PlayOptions
    for w in log.report.warnings:
        print(f'{PROG}: warning: {w}', file=sys.stderr)
    options = PlayOptions(
        rate=a.rate, loops=0 if a.loop else a.loops,
        topics=tuple(a.topics) if a.topics else None, start_offset=a.start_offset,
        duration=a.duration, start_paused=a.start_paused, clock_hz=a.clock,
        wait_for_subscribers=a.wait_for_subscribers, ack_every=a.ack_every)

    def ready(node_name: str) -> None:
        if a.start_paused:
            print(f'paused; call {node_name}/resume or /play_next', flush=True)

    stats = tool.republish(log, options, ros_args, delay=a.delay, on_ready=ready)
    if stats is not None:
        print(f'published {stats.published} messages in {stats.loops} loop(s); lateness mean '
              f'{stats.mean_lateness * 1e3:.2f} ms, max {stats.max_lateness * 1e3:.2f} ms; '
              f'{stats.ack_waits} acknowledgement waits, {stats.ack_timeouts} timed out'
              + (f'; skipped {", ".join(stats.skipped_topics)}' if stats.skipped_topics else ''),
              flush=True)
    return OK
