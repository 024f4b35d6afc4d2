"""``selfstab replay``: the command line of :mod:`selfstab_ros.ros.replay`."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from selfstab_ros.core import SelfStabError, StabilizerConfig
from selfstab_ros.recording.bag import Log, open_log
from selfstab_ros.recording.errors import CorruptRecordingError, RecordingError
from selfstab_ros.ros import replay as tool


def _order_window(text: str) -> float:
    """``--order-window``: the what-if's own rule, checked before the file is read (exit 2)."""
    from selfstab_ros.offline.whatif import check_order_window
    try:
        value = float(text)
        check_order_window(value)
    except SelfStabError as exc:  # before ValueError: ConfigError is one too
        raise argparse.ArgumentTypeError(str(exc)) from None
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number of seconds: {text!r}') from None
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='selfstab replay', description=tool.__doc__.split('\n')[0])
    p.add_argument('file', help='MCAP file (with its split files), rosbag2 bag folder or its '
                   'metadata.yaml')
    p.add_argument('--info', action='store_true', help='print what the file holds and exit')
    p.add_argument('--allow-damaged', action='store_true',
                   help='use a damaged log anyway (what is readable); exit 0')
    g = p.add_argument_group('republishing')
    g.add_argument('--rate', type=float, default=1.0, help='playback rate factor (default 1)')
    g.add_argument('--loop', action='store_true', help='repeat until interrupted')
    g.add_argument('--loops', type=int, default=1, help='repeat this many times (default 1)')
    g.add_argument('--topics', nargs='+', help='only these recorded topics')
    g.add_argument('--clock', type=float, nargs='?', const=100.0, default=0.0, metavar='HZ',
                   help='publish /clock from the recorded time at HZ (default 100 if given)')
    g.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='start S seconds (of log time) after the first message')
    g.add_argument('--duration', type=float, default=0.0, metavar='S',
                   help='play only S seconds of log time (0: to the end)')
    g.add_argument('--start-paused', action='store_true',
                   help='start paused; ~/resume, ~/toggle_paused or ~/play_next go on')
    g.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait up to S seconds until every topic has a subscriber')
    g.add_argument('--delay', type=float, default=0.0, metavar='S',
                   help='sleep S seconds after creating publishers')
    g.add_argument('--ack-every', type=int, default=0, metavar='N',
                   help='also wait for reliable subscribers to acknowledge every N messages '
                   '(bounds memory for a stalled subscriber; 0 off)')
    p.epilog = 'ROS arguments (remapping, node name) follow --ros-args, as for ros2 run.'
    w = p.add_argument_group('what-if (offline, no ROS)')
    w.add_argument('--what-if', metavar='MODEL', nargs='?', const='',
                   help='SafetyModel .npz to run over the states (none: --params-file model_path)')
    w.add_argument('--params-file', help="the supervisor node's --params-file: decide as it did")
    w.add_argument('--node-name', default='supervisor', help='node name in the parameter file')
    w.add_argument('--state-topic', default='state')
    w.add_argument('--nominal-topic', default='nominal_cmd')
    w.add_argument('--cmd-topic', default='cmd')
    w.add_argument('--events-topic', default='supervisor_events')
    w.add_argument('--episodes-topic', default='episodes')
    w.add_argument('--state-fields', default='',
                   help='comma-separated dotted fields making the state (default by type)')
    w.add_argument('--strategy', default='greedy', help='greedy, field or lookahead')
    w.add_argument('--nudge-period', type=int, default=1)
    w.add_argument('--exit-hysteresis', type=int, default=1)
    w.add_argument('--max-nudges', type=int, default=0)
    w.add_argument('--stop-command', type=float, default=-1.0,
                   help="the supervisor's stop command value (grid -1, lander 0)")
    w.add_argument('--order-window', type=_order_window, default=0.01, metavar='S',
                   help='inputs logged less than S seconds before or after a recorded cmd may '
                   'have reached the node in another order: those orders are tried (default '
                   '0.01; wider for a node that lagged its recorder)')
    w.add_argument('--png', help='write the timeline PNG here (default FILE.whatif.png)')
    w.add_argument('--no-png', action='store_true', help='do not write the PNG')
    w.add_argument('--json', action='store_true', help='print the report as JSON')
    return p


def _damage_gate(log: Log, allow: bool) -> bool:
    """Print a damaged log's problems; return whether to go on (not damaged, or allowed)."""
    for line in tool.damage_lines(log, allow):
        print(f'selfstab replay: {line}', file=sys.stderr)
    return allow or not log.report.damaged


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``selfstab replay``; return the exit code.

    0 ok; 1 an error (a missing file, a bad option); 2 corrupt input: a file that is not MCAP
    or a damaged log (unless ``--allow-damaged``), each problem one line naming the file, the
    byte offset and the record.
    """
    raw = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if '--ros-args' in raw:
        at = raw.index('--ros-args')
        raw, ros_args = raw[:at], raw[at:]
    a = _parser().parse_args(raw)
    try:
        log = open_log(a.file)
        if a.info:
            print(tool.describe(log))
            return 0 if _damage_gate(log, a.allow_damaged) else 2
        if not _damage_gate(log, a.allow_damaged):
            return 2
        if a.what_if is not None:
            return _what_if(a)
        return _republish(a, log, ros_args)
    except CorruptRecordingError as exc:
        print(f'selfstab replay: error: {exc}', file=sys.stderr)
        return 2
    except (RecordingError, SelfStabError) as exc:
        print(f'selfstab replay: {exc}', file=sys.stderr)
        return 1


def _what_if(a: argparse.Namespace) -> int:
    from selfstab_ros.extras import output_or_skip

    from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if
    cfg = WhatIfConfig(
        state_topic=a.state_topic, nominal_topic=a.nominal_topic, cmd_topic=a.cmd_topic,
        events_topic=a.events_topic, episodes_topic=a.episodes_topic,
        state_fields=tuple(f.strip() for f in a.state_fields.split(',') if f.strip()),
        stabilizer=StabilizerConfig(strategy=a.strategy, nudge_period=a.nudge_period,
                                    exit_hysteresis=a.exit_hysteresis,
                                    max_nudges=a.max_nudges),
        stop_command=a.stop_command, params_file=a.params_file, node_name=a.node_name,
        order_window=a.order_window, allow_damaged=a.allow_damaged)
    png = None if a.no_png else (a.png or output_or_skip(
        str(Path(a.file).with_suffix('.whatif.png')), 'matplotlib', 'selfstab replay: timeline'))
    result = run_what_if(a.file, a.what_if or None, cfg, png=png)
    if a.json:
        print(json.dumps(result.to_dict(), indent=1, sort_keys=True))
    else:
        print(result.to_text())
        if png:
            print(f'timeline: {png}')
    return 0


def _republish(a: argparse.Namespace, log: Log, ros_args: list[str]) -> int:
    from selfstab_ros.ros.player import PlayOptions
    for w in log.report.warnings:
        print(f'selfstab replay: warning: {w}', file=sys.stderr)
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
    return 0
