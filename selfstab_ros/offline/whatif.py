"""Offline what-if: the supervisor's own arbiter over a recorded run, without ROS.

The recorded messages are fed, in log-time order and at their log times, into the very
:class:`~selfstab_ros.supervisor.arbiter.Arbiter` the node runs, built by
:func:`selfstab_ros.supervisor.prepare.build` from the node's ``--params-file`` (the same
``safe_low``/``safe_high``, ``state_cell_size``, ``between_nudges``, ``trigger``, twist limits and
state fields). Each recorded ``cmd`` is matched with the command the arbiter publishes (for the
timer trigger, a tick at the recorded ``cmd``'s log time; for the event triggers, the command an
input produced, or the watchdog's), and every disagreement is listed with its time, both values
and the arbiter's reason. Without a parameter file, the node's defaults apply (``paired`` when a
nominal topic was recorded, else ``state`` with the nominal taken as given), with the stabilizer
settings of :class:`WhatIfConfig`. Decoding uses the schemas stored in the file.
"""
from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core import SafetyModel, SelfStabError, StabilizerConfig
from selfstab_ros.core.errors import ConfigError
from selfstab_ros.recording.bag import open_log
from selfstab_ros.recording.reader import Recording
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare
from selfstab_ros.supervisor.adapters import FieldStateAdapter, stamp_ns
from selfstab_ros.supervisor.arbiter import Arbiter, Command, Kind

#: The node's ``state_type`` of each recorded message type it can subscribe to.
STATE_TYPE_OF = {
    'std_msgs/msg/Float64MultiArray': 'float64_multi_array',
    'nav_msgs/msg/Odometry': 'odometry',
    'geometry_msgs/msg/PoseStamped': 'pose_stamped',
    'geometry_msgs/msg/Pose2D': 'pose2d',
}
#: Fields of recorded types the node has no ``state_type`` for (read through field paths).
DEFAULT_STATE_FIELDS = {
    'std_msgs/msg/Float32MultiArray': ('data',),
    'geometry_msgs/msg/Pose': ('position.x', 'position.y'),
    'geometry_msgs/msg/Point': ('x', 'y', 'z'),
}
_BAD_INPUT = (SelfStabError, AttributeError, TypeError, ValueError, OverflowError)


@dataclass(frozen=True)
class WhatIfConfig:
    """Which topics to read and how to run the stabilizer.

    Attributes:
        state_topic, nominal_topic, cmd_topic, events_topic, episodes_topic: recorded topic
            names; a relative name matches ``/name`` or a unique ``.../name``.
        state_fields: dotted field paths that make the state vector; empty: the node's
            default of the recorded type (the parameter file's ``state_fields`` win).
        stabilizer: the stabilizer's parameters (without a parameter file).
        stop_command: the Int32 stop command (without a parameter file; grid -1, lander 0).
        reset_on_episode: forget the running recovery when an episode ends (the node does
            not, so a what-if reproducing it does not either).
        params_file: the node's ``--params-file``: every setting from it, as the node had it.
        node_name: the node name whose sections of the parameter file apply.
        order_window: inputs logged less than this many seconds before or after a recorded
            cmd may have reached the node in another order than the recorder logged them
            (other processes, other queues): those orders are tried, and the first one
            reproducing the cmd is kept.
        allow_damaged: analyse a log the reader reports damaged (else ConfigError).

    """

    state_topic: str = 'state'
    nominal_topic: str = 'nominal_cmd'
    cmd_topic: str = 'cmd'
    events_topic: str = 'supervisor_events'
    episodes_topic: str = 'episodes'
    state_fields: tuple[str, ...] = ()
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    stop_command: float = -1
    reset_on_episode: bool = False
    params_file: str | None = None
    node_name: str = 'supervisor'
    order_window: float = 0.01
    allow_damaged: bool = False


@dataclass(frozen=True)
class Disagreement:
    """One recorded ``cmd`` the arbiter does not reproduce (or one it publishes unrecorded).

    ``time`` is seconds since the first state; ``recorded``/``what_if`` the command values
    (None: none); ``reason`` the arbiter's reason for its command.
    """

    time: float
    recorded: Any
    what_if: Any
    reason: str


@dataclass
class WhatIfResult:
    """Per-state arrays and summary statistics of a what-if run."""

    path: Path
    steps: int
    duration: float
    time: np.ndarray
    states: np.ndarray
    distance_to_safety: np.ndarray
    safe: np.ndarray
    legitimate: np.ndarray
    mode: list[str]
    would_override: np.ndarray
    recorded_override: np.ndarray  # 1 override, 0 pass-through, -1 unknown (no cmd/nominal)
    command_agrees: np.ndarray  # 1 agrees, 0 differs, -1 unknown
    recoveries: dict[str, Any]
    recorded_events: dict[str, Any]
    invalid_states: int = 0
    warnings: list[str] = field(default_factory=list)
    recorded_cmds: int = 0
    matched_cmds: int = 0
    disagreements: list[Disagreement] = field(default_factory=list)
    reordered_cmds: int = 0  # cmds reproduced only with inputs in another order than logged
    #: the seconds around a cmd within which other orders were tried (the config's)
    order_window: float = WhatIfConfig.order_window
    learned_model: SafetyModel | None = None  # with learning on: the model as learned here
    learned: int = 0

    def interventions(self) -> list[tuple[float, float, int]]:
        """Return ``(start s, end s, steps)`` of each run of consecutive would-override steps."""
        out = []
        k, n = 0, len(self.would_override)
        while k < n:
            if self.would_override[k]:
                j = k
                while j + 1 < n and self.would_override[j + 1]:
                    j += 1
                out.append((float(self.time[k]), float(self.time[j]), j - k + 1))
                k = j + 1
            else:
                k += 1
        return out

    def comparison(self) -> dict[str, Any]:
        """Compare would-override against the recorded supervisor, step by step."""
        known = self.recorded_override >= 0
        w = self.would_override.astype(bool) & known
        r = (self.recorded_override == 1) & known
        agree = self.command_agrees[self.command_agrees >= 0]
        return {
            'steps_with_recorded_commands': int(known.sum()),
            'both_override': int((w & r).sum()),
            'only_what_if': int((w & ~r).sum()),
            'only_recorded': int((~w & r & known).sum()),
            'neither': int((~w & ~r & known).sum()),
            'override_agreement': float(((w == r) & known).sum() / known.sum())
            if known.any() else None,
            'command_agreement': float(agree.mean()) if len(agree) else None,
            'recorded_cmds': self.recorded_cmds,
            'cmd_stream_agreement': self.matched_cmds / self.recorded_cmds
            if self.recorded_cmds else None,
            'disagreements': len(self.disagreements),
            'reordered_cmds': self.reordered_cmds,
            'order_window_s': self.order_window,
        }

    def to_dict(self) -> dict[str, Any]:
        """Return the summary (no per-step arrays) as JSON-serialisable values."""
        return {
            'file': str(self.path), 'states': self.steps, 'duration_s': self.duration,
            'invalid_states': self.invalid_states,
            'would_override_steps': int(self.would_override.sum()),
            'interventions': len(self.interventions()), 'recoveries': self.recoveries,
            'recorded_events': self.recorded_events, 'comparison': self.comparison(),
            'warnings': self.warnings,
            'disagreement_list': [
                {'time': d.time, 'recorded': d.recorded, 'what_if': d.what_if,
                 'reason': d.reason} for d in self.disagreements[:1000]],
        }

    def to_text(self) -> str:
        """Return a human-readable report."""
        d = self.to_dict()
        rec, cmp_, ev = d['recoveries'], d['comparison'], d['recorded_events']
        lines = [
            f'what-if over {self.path}: {self.steps} states, {self.duration:.2f} s',
            f'  would intervene on {d["would_override_steps"]} steps in '
            f'{d["interventions"]} interventions'
            + (f'; {self.invalid_states} invalid states (stop)' if self.invalid_states else ''),
            f'  recoveries: {rec["started"]} started, {rec["ended"]} ended, {rec["aborted"]} '
            f'aborted; recovery time mean {_fmt(rec["mean_time"])} max {_fmt(rec["max_time"])} '
            f'steps; extent mean {_fmt(rec["mean_extent"])}; nudges {rec["nudges"]}',
        ]
        for start, end, steps in self.interventions()[:10]:
            lines.append(f'    t={start:.3f}..{end:.3f} s ({steps} steps)')
        if len(self.interventions()) > 10:
            lines.append(f'    ... {len(self.interventions()) - 10} more')
        lines.append(
            f'  recorded supervisor: {cmp_["steps_with_recorded_commands"]} steps with cmd and '
            f'nominal; overrides both {cmp_["both_override"]}, only what-if '
            f'{cmp_["only_what_if"]}, only recorded {cmp_["only_recorded"]}; override '
            f'agreement {_pct(cmp_["override_agreement"])}, command agreement '
            f'{_pct(cmp_["command_agreement"])}')
        if self.recorded_cmds:
            lines.append(f'  recorded cmd stream: {self.matched_cmds} of {self.recorded_cmds} '
                         f'reproduced ({_pct(cmp_["cmd_stream_agreement"])}); '
                         f'{len(self.disagreements)} disagreements; {self.reordered_cmds} '
                         'matched with inputs taken in another order than logged (within '
                         f'{1e3 * self.order_window:g} ms)')
            for x in self.disagreements[:20]:
                lines.append(f'    t={x.time:.3f} s: recorded {x.recorded!r}, what-if '
                             f'{x.what_if!r} ({x.reason})')
            if len(self.disagreements) > 20:
                lines.append(f'    ... {len(self.disagreements) - 20} more (--json lists them)')
        if ev['messages']:
            lines.append(f'  recorded events: {ev["kinds"]}; recorded recovery time mean '
                         f'{_fmt(ev["mean_time"])} steps')
        lines += [f'  warning: {x}' for x in self.warnings]
        return '\n'.join(lines)


def _fmt(x: float | None) -> str:
    return '-' if x is None else f'{x:.2f}'


def _pct(x: float | None) -> str:
    return '-' if x is None else f'{100 * x:.1f}%'


def _open_log(path: str | os.PathLike[str]) -> Any:
    """Open the log: one MCAP, a split set or a rosbag2 bag folder, with its damage report."""
    return open_log(path)


def _match_topic(rec: Recording, name: str) -> str | None:
    topics = rec.topics
    if name in topics:
        return name
    if f'/{name}' in topics:
        return f'/{name}'
    if not name.startswith('/'):
        found = [t for t in topics if t.endswith(f'/{name}')]
        if len(found) == 1:
            return found[0]
    return None


def _field(msg: Any, path: str) -> Any:
    value = msg
    for part in path.split('.'):
        value = getattr(value, part)
    return value


def state_vector(msg: Any, fields: Sequence[str]) -> list[float]:
    """Return the state vector of a decoded message from dotted field paths."""
    out: list[float] = []
    for path in fields:
        v = _field(msg, path)
        if isinstance(v, (list, tuple, np.ndarray)):
            out.extend(float(x) for x in v)
        else:
            out.append(float(v))
    return out


def command_value(msg: Any) -> Any:
    """Return a comparable value of a command message (Int32 data, Twist components, ...)."""
    if hasattr(msg, 'data'):
        return msg.data
    twist = getattr(msg, 'twist', msg)
    if hasattr(twist, 'linear') and hasattr(twist, 'angular'):
        lin, ang = twist.linear, twist.angular
        return (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    return repr(msg)


def _summary(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _supervision(rec: Recording, state_topic: str, model: Any, cfg: WhatIfConfig,
                 has_nominal: bool) -> tuple[prepare.Supervision, Any]:
    """Build what the node had: from the parameter file, or the node's defaults."""
    recorded_type = rec.topics[state_topic].type
    safety = model
    if isinstance(model, (str, os.PathLike)):
        safety = SafetyModel.load(model)
    if cfg.params_file:
        try:
            p, flat = supervisor_params.load_params_file(cfg.params_file, cfg.node_name)
        except SelfStabError as exc:
            raise ConfigError(str(exc)) from None
        if cfg.state_fields:
            p = p.replace({'state_fields': list(cfg.state_fields)})
        if safety is None:
            safety = SafetyModel.load(prepare.resolve_model_path(p.model_path))
    else:
        if safety is None:
            raise ConfigError('give a model or a parameter file with model_path')
        flat = {'commands.stop': int(cfg.stop_command), 'commands.hold': int(cfg.stop_command)}
        sc = cfg.stabilizer
        p = supervisor_params.params_from_values({
            'trigger': 'paired' if has_nominal else 'state',
            'strategy': sc.strategy, 'nudge_period': sc.nudge_period,
            'exit_hysteresis': sc.exit_hysteresis, 'max_nudges': sc.max_nudges,
            'block_after': sc.block_after, 'target_tolerance': sc.target_tolerance,
            'state_type': STATE_TYPE_OF.get(recorded_type, 'float64_multi_array'),
            'state_fields': list(cfg.state_fields), 'state_timeout': 3600.0,
            'nominal_timeout': 3600.0, 'max_stamp_ahead': 3600.0, 'stamp_jump': 3600.0})
    own_type = STATE_TYPE_OF.get(recorded_type)
    custom = None
    if own_type is None:
        fields = cfg.state_fields or DEFAULT_STATE_FIELDS.get(recorded_type, ())
        if not fields:
            raise ConfigError(f'no default state fields for {recorded_type}; set '
                                     '--state-fields (dotted paths, e.g. pose.position.x)')
        custom = FieldStateAdapter(fields)
        p = p.replace({'state_type': 'float64_multi_array', 'state_fields': []})
    elif cfg.params_file and own_type != p.state_type:
        raise ConfigError(f'{state_topic} holds {recorded_type}, but the parameter file '
                                 f'says state_type {p.state_type!r}')
    try:
        sup = prepare.build(p, safety, lambda name, default, _: flat.get(name, default))
    except SelfStabError as exc:
        raise ConfigError(f'the parameters do not fit the model: {exc}') from None
    if custom is not None:
        if custom.dim != sup.model.dim:
            raise ConfigError(
                f'{state_topic} gives {custom.dim} values with fields {list(custom.fields)}; '
                f'the model expects {sup.model.dim} ({", ".join(sup.model.state_names)})')
        sup.state_adapter = custom
    return sup, recorded_type


def check_order_window(seconds: float) -> None:
    """Raise ConfigError unless ``seconds`` is a finite, non-negative order window."""
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ConfigError(f'order_window must be finite and >= 0 seconds, got {seconds!r}')


def run_what_if(path: str | os.PathLike[str],
                model: str | os.PathLike[str] | SafetyModel | None,
                config: WhatIfConfig | None = None, *,
                png: str | os.PathLike[str] | None = None) -> WhatIfResult:
    """Run the what-if analysis over a recording; optionally write the PNG timeline.

    ``model`` may be None with a parameter file naming ``model_path``.

    Raises:
        RecordingError: the file cannot be read (not MCAP: CorruptRecordingError).
        ModelFormatError: the model file is bad.
        ConfigError: the state topic is missing or cannot be decoded, its fields do
            not match the model's dimension, or the parameter file does not fit, or
            ``order_window`` is negative or not finite.

    """
    cfg = config or WhatIfConfig()
    check_order_window(cfg.order_window)
    rec = _open_log(path)
    if getattr(rec.report, 'damaged', False) and not cfg.allow_damaged:
        raise ConfigError(f'{path} is damaged ({"; ".join(rec.report.warnings[:3])}); '
                                 'allow_damaged (--allow-damaged) analyses what is readable')
    warnings = rec.report.warnings
    state_topic = _match_topic(rec, cfg.state_topic)
    if state_topic is None:
        raise ConfigError(
            f'state topic {cfg.state_topic!r} is not in {rec.path} (recorded: '
            f'{", ".join(sorted(rec.topics)) or "none"}); set --state-topic')
    decode_state = rec.decoder(state_topic)
    if decode_state is None:
        raise ConfigError(f'state topic {state_topic} cannot be decoded: '
                                 + '; '.join(warnings[-1:]))
    others: dict[str, tuple[str, Any]] = {}
    for role, name in (('nominal', cfg.nominal_topic), ('cmd', cfg.cmd_topic),
                       ('events', cfg.events_topic), ('episodes', cfg.episodes_topic)):
        topic = _match_topic(rec, name)
        if topic is None:
            rec.report.warn(f'{role} topic {name!r} not recorded; '
                            + ('no comparison with the recorded supervisor'
                               if role in ('nominal', 'cmd') else f'{role} ignored'))
            continue
        dec = rec.decoder(topic)
        if dec is not None:
            others[topic] = (role, dec)
    roles = {role for role, _ in others.values()}
    sup, state_type = _supervision(rec, state_topic, model, cfg, 'nominal' in roles)
    if 'cmd' not in roles and sup.params.trigger == 'timer':
        rec.report.warn('no cmd recorded to tick at: the timer trigger is run as state')
        sup.params = sup.params.replace({'trigger': 'state'})
    arbiter = sup.new_arbiter(active=True)
    safety = sup.model
    stamped = sup.params.state_type in ('odometry', 'pose_stamped')
    nominal_stamped = sup.params.nominal_type == 'twist_stamped'
    times: list[int] = []
    states: list[list[float]] = []
    d_z: list[float] = []
    safe: list[bool] = []
    legit: list[bool] = []
    modes: list[str] = []
    would: list[bool] = []
    nominal: list[Any] = []
    cmd: list[Any] = []
    what_cmd: list[Any] = []
    waiting: list[int] = []  # states whose command is still to come
    produced: list[Command] = []
    disagreements: list[Disagreement] = []
    rec_times: list[float] = []
    extents: list[float] = []
    kinds: dict[str, int] = {}
    recorded_times: list[float] = []
    events_seen = 0
    invalid = 0
    recorded_cmds = matched = reordered = 0
    dim = safety.dim
    nan_state = [math.nan] * dim

    def took(command: Command | None) -> None:
        if command is None:
            return
        for ev in command.events:
            if ev.kind == 'ended' and ev.steps is not None:
                rec_times.append(ev.steps)
            if ev.kind == 'started' and ev.extent is not None:
                extents.append(ev.extent)
        mode = (command.decision.mode.value if command.decision is not None
                else 'stop' if command.kind is Kind.STOP else 'safe')
        value = sup.command_value(command)
        for k in waiting:
            modes[k] = mode
            would[k] = command.kind is not Kind.NOMINAL
            what_cmd[k] = value
        waiting.clear()
        if 'cmd' in roles:
            produced.append(command)

    topics = [state_topic, *others]
    t0: int | None = None
    window = int(cfg.order_window * 1e9)
    pending: list[tuple[int, str, Any, str, int | None]] = []  # inputs not yet given

    def give(target: Arbiter, item: tuple[int, str, Any, str, int | None]) -> Command | None:
        t, role, value, error, stamp = item
        if role == 'state':
            if 'nominal' not in roles:  # no recorded nominal: it is taken as given
                target.on_nominal(t, None, payload=None)
            return target.on_state(t, value, error=error, stamp_ns=stamp, clock_ns=t)
        action, payload = value
        return target.on_nominal(t, action, error=error, payload=payload, stamp_ns=stamp,
                                 clock_ns=t)

    def settle(t: int, recorded: Any) -> None:
        """Match one recorded cmd.

        The inputs logged within the order window of it (the recorder's order across topics
        is not the node's) may have reached the node after it decided, before it although
        logged after, or in another order: try the orders (those logged before it, then fewer,
        then some logged after; each as logged, states first, nominals first) and keep the
        first that reproduces the cmd.
        """
        nonlocal arbiter, matched, reordered
        # a file's messages are close to, not exactly in, log-time order: sort what is open
        certain = sorted((x for x in pending if x[0] < t - window), key=lambda x: x[0])
        ambiguous = sorted((x for x in pending if x[0] >= t - window), key=lambda x: x[0])
        before = sum(1 for x in ambiguous if x[0] <= t)
        for item in certain:
            took(give(arbiter, item))
        options: list[list[int]] = []
        counts = [*range(before, -1, -1), *range(before + 1, len(ambiguous) + 1)]
        for j in counts:
            natural = list(range(j))
            for order in (natural,
                          sorted(natural, key=lambda i: ambiguous[i][1] != 'state'),
                          sorted(natural, key=lambda i: ambiguous[i][1] == 'state')):
                if order not in options:
                    options.append(order)
        chosen = None
        for order in options:
            trial = arbiter if len(options) == 1 else _checkpoint(arbiter)
            made = [c for c in (give(trial, ambiguous[i]) for i in order) if c is not None]
            queue = produced + made
            ticked = trial.tick(t) if not queue else None
            mine = queue[0] if queue else ticked
            if len(options) == 1 or (mine is not None
                                      and _same(sup.command_value(mine), recorded)):
                chosen = (order, trial, made, ticked)
                break
        if chosen is None:  # no order reproduces it: the natural one, reported
            order = options[0]
            made = [c for c in (give(arbiter, ambiguous[i]) for i in order) if c is not None]
            ticked = arbiter.tick(t) if not (produced or made) else None
            chosen = (order, arbiter, made, ticked)
        order, arbiter, made, ticked = chosen
        if order != options[0]:
            reordered += 1
        used = set(order)
        del pending[:]
        pending.extend(x for i, x in enumerate(ambiguous) if i not in used)
        for c in made:
            took(c)
        took(ticked)
        if not produced:
            disagreements.append(Disagreement((t - (t0 or t)) / 1e9, recorded, None,
                                              'no command due offline'))
            return
        mine = produced.pop(0)
        expected = sup.command_value(mine)
        if _same(expected, recorded):
            matched += 1
        else:
            disagreements.append(Disagreement((t - (t0 or t)) / 1e9, recorded, expected,
                                              mine.reason))

    waiting_cmds: list[tuple[int, Any]] = []  # settled once the window after them was read
    for m in rec.messages(topics):
        t = m.log_time
        if t0 is None:
            t0 = t
        while waiting_cmds and waiting_cmds[0][0] + window < t:
            settle(*waiting_cmds.pop(0))
        if m.topic == state_topic:
            msg = decode_state(m.data)
            vec, error, stamp = None, '', None
            try:
                if stamped:
                    frame = sup.params.state_frame_id
                    if frame and msg.header.frame_id != frame:
                        raise ValueError(f'state frame_id {msg.header.frame_id!r}, expected '
                                         f'{frame!r}')
                    stamp = stamp_ns(msg)
                vec = sup.state_adapter.convert(msg)
            except _BAD_INPUT as exc:
                error = str(exc)
                if 'values, expected' in error or 'give' in error:
                    raise ConfigError(
                        f'{state_topic} ({state_type}) does not fit the model: {error}; the '
                        f'model expects {dim} values ({", ".join(safety.state_names)})'
                    ) from None
            times.append(t)
            waiting.append(len(times) - 1)
            if vec is None:
                invalid += 1
                states.append(nan_state)
                d_z.append(math.nan)
                safe.append(False)
                legit.append(False)
            else:
                states.append([float(v) for v in vec])
                d_z.append(safety.distance_to_safety(vec))
                safe.append(safety.is_safe(vec))
                legit.append(safety.is_legitimate(vec))
            modes.append('stop')
            would.append(True)
            what_cmd.append(None)
            nominal.append(None)
            cmd.append(None)
            item = (t, 'state', vec, error, stamp)
            if 'cmd' in roles:
                pending.append(item)
            else:
                took(give(arbiter, item))
            continue
        role, dec = others[m.topic]
        try:
            msg = dec(m.data)
        except Exception as exc:  # noqa: BLE001 - one undecodable message is a warning
            rec.report.warn(f'{m.topic}: undecodable message skipped ({exc})')
            continue
        if role == 'nominal':
            value: Any = (None, None)
            error, stamp = '', None
            try:
                if nominal_stamped:
                    frame = sup.params.nominal_frame_id
                    if frame and msg.header.frame_id != frame:
                        raise ValueError(f'nominal frame_id {msg.header.frame_id!r}, expected '
                                         f'{frame!r}')
                    stamp = stamp_ns(msg)
                value = sup.read_nominal(msg)
            except _BAD_INPUT as exc:
                error = str(exc)
            pending.append((t, 'nominal', value, error, stamp))
            if times and nominal[-1] is None:
                nominal[-1] = command_value(msg)
        elif role == 'cmd':
            recorded_cmds += 1
            recorded_value = command_value(msg)
            if times and cmd[-1] is None:
                cmd[-1] = recorded_value
            waiting_cmds.append((t, recorded_value))
        elif role == 'episodes':
            if cfg.reset_on_episode and arbiter.stabilizer is not None:
                arbiter.stabilizer.reset()
        elif role == 'events':
            events_seen += 1
            try:
                body = json.loads(msg.data)
            except (ValueError, AttributeError):
                rec.report.warn(f'{m.topic}: a message is not JSON')
                continue
            kind = str(body.get('kind', '?')) if isinstance(body, dict) else '?'
            kinds[kind] = kinds.get(kind, 0) + 1
            if kind == 'ended' and isinstance(body.get('steps'), (int, float)):
                recorded_times.append(float(body['steps']))
    while waiting_cmds:
        settle(*waiting_cmds.pop(0))
    for item in pending:
        took(give(arbiter, item))
    for mine in produced:
        disagreements.append(Disagreement((times[-1] - (t0 or 0)) / 1e9 if times else 0.0,
                                          None, sup.command_value(mine),
                                          f'not recorded: {mine.reason}'))
    n = len(times)
    recorded = np.full(n, -1, dtype=np.int8)
    agrees = np.full(n, -1, dtype=np.int8)
    for k in range(n):
        if nominal[k] is not None and cmd[k] is not None:
            recorded[k] = int(not _same(cmd[k], nominal[k]))
        if cmd[k] is not None and what_cmd[k] is not None:
            agrees[k] = int(_same(what_cmd[k], cmd[k]))
    first = times[0] if times else 0
    rec_counts = arbiter.recoveries
    result = WhatIfResult(
        path=rec.path, steps=n, duration=(times[-1] - first) / 1e9 if n else 0.0,
        time=(np.asarray(times, dtype=np.int64) - first) / 1e9,
        states=np.asarray(states, dtype=np.float64).reshape(n, dim),
        distance_to_safety=np.asarray(d_z, dtype=np.float64), safe=np.asarray(safe, bool),
        legitimate=np.asarray(legit, bool), mode=modes, would_override=np.asarray(would, bool),
        recorded_override=recorded, command_agrees=agrees,
        recoveries={'started': rec_counts['started'], 'ended': rec_counts['ended'],
                    'aborted': rec_counts['aborted'], 'nudges': arbiter.nudges,
                    'mean_time': _summary(rec_times),
                    'max_time': max(rec_times) if rec_times else None,
                    'mean_extent': _summary(extents)},
        recorded_events={'messages': events_seen, 'kinds': kinds,
                         'mean_time': _summary(recorded_times)},
        invalid_states=invalid, warnings=list(warnings), recorded_cmds=recorded_cmds,
        matched_cmds=matched, disagreements=disagreements, reordered_cmds=reordered,
        order_window=cfg.order_window,
        learned_model=arbiter.stabilizer.model if arbiter.learning and arbiter.stabilizer
        else None, learned=arbiter.learned)
    if png is not None:
        write_timeline(result, png, state_names=safety.state_names)
    return result


def _checkpoint(arbiter: Arbiter) -> Arbiter:
    """Return an independent copy of the arbiter to try an input order on.

    The model and the target index are shared (they do not change while replaying) unless
    learning is on, when they are copied too.
    """
    memo: dict[int, Any] = {}
    stab = arbiter.stabilizer
    if stab is not None and not arbiter.learning:
        memo[id(stab.model)] = stab.model
        targets = getattr(stab, '_targets', None)
        if targets is not None:
            memo[id(targets)] = targets
    return copy.deepcopy(arbiter, memo)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
        return all(float(x) == float(y) for x, y in zip(a, b))
    return bool(a == b)


def write_timeline(result: WhatIfResult, path: str | os.PathLike[str],
                   state_names: Sequence[str] = ()) -> Path:
    """Write the PNG timeline: state, d_Z, Z and L, overrides (what-if and recorded)."""
    from selfstab_ros.extras import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = result.time
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(11, 8), constrained_layout=True)
    for i in range(result.states.shape[1] if result.states.ndim == 2 else 0):
        label = state_names[i] if i < len(state_names) else f'x{i}'
        axes[0].plot(t, result.states[:, i], lw=0.8, label=label)
    axes[0].set_ylabel('state')
    if result.states.ndim == 2 and result.states.shape[1] <= 8:
        axes[0].legend(loc='upper right', fontsize='small', ncol=4)
    axes[1].plot(t, result.distance_to_safety, lw=0.8, color='tab:red')
    axes[1].set_ylabel('d_Z')
    axes[2].step(t, result.safe.astype(int), where='post', lw=0.8, label='Z')
    axes[2].step(t, result.legitimate.astype(int) * 0.9, where='post', lw=0.8, label='L (x0.9)')
    axes[2].set_ylabel('Z, L')
    axes[2].set_ylim(-0.1, 1.1)
    axes[2].legend(loc='upper right', fontsize='small')
    axes[3].step(t, result.would_override.astype(int), where='post', lw=0.8,
                 label='what-if override')
    rec = np.where(result.recorded_override >= 0, result.recorded_override, np.nan)
    axes[3].step(t, rec * 0.8, where='post', lw=0.8, label='recorded override (x0.8)')
    axes[3].set_ylabel('override')
    axes[3].set_ylim(-0.1, 1.1)
    axes[3].set_xlabel('time since first state [s]')
    axes[3].legend(loc='upper right', fontsize='small')
    axes[0].set_title(f'what-if timeline: {result.path.name}')
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
