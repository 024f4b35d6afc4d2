"""Offline what-if: run a SafetyModel's Stabilizer over a recorded state stream, without ROS.

For every recorded state the stabilizer decides as the supervisor node would; the report says
where it would have intervened (nudge or stop), its recovery statistics, and how that compares
with what the recorded supervisor did: per state, the ``cmd`` that followed it against the
``nominal_cmd`` (an override when they differ), and the recorded ``supervisor_events``. Topics
and the fields that make the state vector are configurable, so files written by other tools
(rosbag2, Foxglove) work too. Decoding uses the schemas stored in the file.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core import InvalidInputError, Mode, SafetyModel, Stabilizer, StabilizerConfig
from selfstab_ros.recording.errors import ConfigurationError
from selfstab_ros.recording.reader import Recording

#: Fields that make the state vector, by message type, when none are configured.
DEFAULT_STATE_FIELDS = {
    'std_msgs/msg/Float64MultiArray': ('data',),
    'std_msgs/msg/Float32MultiArray': ('data',),
    'nav_msgs/msg/Odometry': ('pose.pose.position.x', 'pose.pose.position.y'),
    'geometry_msgs/msg/PoseStamped': ('pose.position.x', 'pose.position.y'),
    'geometry_msgs/msg/Pose': ('position.x', 'position.y'),
    'geometry_msgs/msg/Pose2D': ('x', 'y', 'theta'),
    'geometry_msgs/msg/Point': ('x', 'y', 'z'),
}


@dataclass(frozen=True)
class WhatIfConfig:
    """Which topics to read and how to run the stabilizer.

    Attributes:
        state_topic, nominal_topic, cmd_topic, events_topic, episodes_topic: recorded topic
            names; a relative name matches ``/name`` or a unique ``.../name``.
        state_fields: dotted field paths that make the state vector (a list field extends it);
            empty: by type (``DEFAULT_STATE_FIELDS``).
        stabilizer: the stabilizer's parameters.
        stop_command: the command value the supervisor publishes for STOP (grid -1, lander 0).
        reset_on_episode: forget the running recovery when an episode ends.

    """

    state_topic: str = 'state'
    nominal_topic: str = 'nominal_cmd'
    cmd_topic: str = 'cmd'
    events_topic: str = 'supervisor_events'
    episodes_topic: str = 'episodes'
    state_fields: tuple[str, ...] = ()
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    stop_command: float = -1
    reset_on_episode: bool = True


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
        if ev['messages']:
            lines.append(f'  recorded events: {ev["kinds"]}; recorded recovery time mean '
                         f'{_fmt(ev["mean_time"])} steps')
        lines += [f'  warning: {x}' for x in self.warnings]
        return '\n'.join(lines)


def _fmt(x: float | None) -> str:
    return '-' if x is None else f'{x:.2f}'


def _pct(x: float | None) -> str:
    return '-' if x is None else f'{100 * x:.1f}%'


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


def run_what_if(path: str | os.PathLike[str], model: str | os.PathLike[str] | SafetyModel,
                config: WhatIfConfig | None = None, *,
                png: str | os.PathLike[str] | None = None) -> WhatIfResult:
    """Run the what-if analysis over a recording; optionally write the PNG timeline.

    Raises:
        RecordingError: the file cannot be read (not MCAP: CorruptRecordingError).
        ModelFormatError: the model file is bad.
        ConfigurationError: the state topic is missing or cannot be decoded, or its fields do
            not match the model's dimension.

    """
    cfg = config or WhatIfConfig()
    safety = model if isinstance(model, SafetyModel) else SafetyModel.load(model)
    rec = Recording(path)
    warnings = rec.report.warnings
    state_topic = _match_topic(rec, cfg.state_topic)
    if state_topic is None:
        raise ConfigurationError(
            f'state topic {cfg.state_topic!r} is not in {rec.path} (recorded: '
            f'{", ".join(sorted(rec.topics)) or "none"}); set --state-topic')
    decode_state = rec.decoder(state_topic)
    if decode_state is None:
        raise ConfigurationError(f'state topic {state_topic} cannot be decoded: '
                                 + '; '.join(warnings[-1:]))
    state_type = rec.topics[state_topic].type
    fields = cfg.state_fields or DEFAULT_STATE_FIELDS.get(state_type, ())
    if not fields:
        raise ConfigurationError(f'no default state fields for {state_type}; set '
                                 '--state-fields (dotted paths, e.g. pose.position.x)')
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
    stab = Stabilizer(safety, cfg.stabilizer)
    times: list[int] = []
    states: list[list[float]] = []
    d_z: list[float] = []
    safe: list[bool] = []
    legit: list[bool] = []
    modes: list[str] = []
    would: list[bool] = []
    what_cmd: list[Any] = []
    nominal: list[Any] = []
    cmd: list[Any] = []
    rec_times: list[float] = []
    extents: list[float] = []
    kinds: dict[str, int] = {}
    recorded_times: list[float] = []
    events_seen = 0
    invalid = 0
    dim = safety.dim
    nan_state = [math.nan] * dim
    topics = [state_topic, *others]
    for m in rec.messages(topics):
        if m.topic == state_topic:
            try:
                vec = state_vector(decode_state(m.data), fields)
            except (AttributeError, TypeError, ValueError) as exc:
                raise ConfigurationError(
                    f'state fields {list(fields)} do not fit {state_type}: {exc}') from None
            if len(vec) != dim:
                raise ConfigurationError(
                    f'{state_topic} gives {len(vec)} values with fields {list(fields)}; the '
                    f'model expects {dim} ({", ".join(safety.state_names)})')
            try:
                d = stab.step(vec)
            except InvalidInputError:
                invalid += 1
                times.append(m.log_time)
                states.append(nan_state)
                d_z.append(math.nan)
                safe.append(False)
                legit.append(False)
                modes.append(Mode.STOP.value)
                would.append(True)
                what_cmd.append(cfg.stop_command)
                nominal.append(None)
                cmd.append(None)
                continue
            times.append(m.log_time)
            states.append(vec)
            d_z.append(d.distance_to_safety)
            safe.append(d.safe)
            legit.append(d.legitimate)
            modes.append(d.mode.value)
            would.append(d.mode in (Mode.NUDGE, Mode.STOP))
            what_cmd.append(d.action if d.mode is Mode.NUDGE else
                            cfg.stop_command if d.mode is Mode.STOP else None)
            nominal.append(None)
            cmd.append(None)
            for ev in d.events:
                if ev.kind == 'ended':
                    rec_times.append(ev.steps)
                if ev.kind == 'started':
                    extents.append(ev.extent)
            continue
        role, dec = others[m.topic]
        try:
            msg = dec(m.data)
        except Exception as exc:  # noqa: BLE001 - one undecodable message is a warning
            rec.report.warn(f'{m.topic}: undecodable message skipped ({exc})')
            continue
        if role == 'episodes':
            if cfg.reset_on_episode:
                stab.reset()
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
        elif times:
            # the first nominal / cmd after a state belongs to that state's control step
            slot = nominal if role == 'nominal' else cmd
            if slot[-1] is None:
                slot[-1] = command_value(msg)
    n = len(times)
    recorded = np.full(n, -1, dtype=np.int8)
    agrees = np.full(n, -1, dtype=np.int8)
    for k in range(n):
        if nominal[k] is not None and cmd[k] is not None:
            recorded[k] = int(cmd[k] != nominal[k])
            expected = what_cmd[k] if what_cmd[k] is not None else nominal[k]
            agrees[k] = int(_same(expected, cmd[k]))
    t0 = times[0] if times else 0
    result = WhatIfResult(
        path=rec.path, steps=n, duration=(times[-1] - t0) / 1e9 if n else 0.0,
        time=(np.asarray(times, dtype=np.int64) - t0) / 1e9,
        states=np.asarray(states, dtype=np.float64).reshape(n, dim),
        distance_to_safety=np.asarray(d_z, dtype=np.float64), safe=np.asarray(safe, bool),
        legitimate=np.asarray(legit, bool), mode=modes, would_override=np.asarray(would, bool),
        recorded_override=recorded, command_agrees=agrees,
        recoveries={'started': stab.recoveries_started, 'ended': stab.recoveries_ended,
                    'aborted': stab.recoveries_aborted, 'nudges': stab.total_nudges,
                    'mean_time': _summary(rec_times),
                    'max_time': max(rec_times) if rec_times else None,
                    'mean_extent': _summary(extents)},
        recorded_events={'messages': events_seen, 'kinds': kinds,
                         'mean_time': _summary(recorded_times)},
        invalid_states=invalid, warnings=list(warnings))
    if png is not None:
        write_timeline(result, png, state_names=safety.state_names)
    return result


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    return bool(a == b)


def write_timeline(result: WhatIfResult, path: str | os.PathLike[str],
                   state_names: Sequence[str] = ()) -> Path:
    """Write the PNG timeline: state, d_Z, Z and L, overrides (what-if and recorded)."""
    import matplotlib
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
