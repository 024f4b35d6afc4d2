"""Learning a SafetyModel from recorded logs, exactly as the supervisor learns online.

``learn_log`` gives one log's state and command messages, in the order they reached the node
(:mod:`selfstab_ros.offline.feed`, shared with the what-if), to the supervisor's own
:class:`~selfstab_ros.supervisor.arbiter.Arbiter`, built from what the supervisor ran
(:mod:`selfstab_ros.offline.setup`: the params files given, else the supervisor config recorded
in the log, then ``-p`` overrides): the same input reading (field paths, frame check,
quantization, twist matching), the same freshness rule (a gap longer than ``state_timeout`` or
``nominal_timeout`` is stale and starts afresh), the same control-step pairing (``trigger``),
and learning on. A transition (s, a, s')
is learned when a fresh state is consumed and every command published since the previous fresh
state was the same configured action, which is what the node's learning mode records; so a
model learned offline equals one the node learns online from the same stream. A damaged log
is refused unless ``allow_damaged``. Watchdog ticks are replayed at ``rate_hz`` from the first
message; with ``trigger: timer`` the control steps
themselves are those ticks, so an offline run matches an online one only up to the phase of
the node's timer (``state`` and ``paired`` are exact).

The robot's executed command is the arbiter's nominal input: the policy's command when no
supervisor ran (``--nominal-topic cmd_vel``), the supervisor's ``cmd`` when one did. By default
supervision is off (``enabled: false``) so the command passes through as the robot executed it;
``enabled`` from the params file (``as_deployed``) reproduces a supervised online run.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.omega import Omega

#: stop kinds that mean the input went stale or missing (a gap in the log)
_GAP_STOPS = ('stale state', 'stale nominal', 'no state', 'no nominal')
#: stop kinds of an input problem: the arbiter forgets the learning step
_INPUT_STOPS = _GAP_STOPS + ('inactive', 'bad state', 'bad nominal', 'error')


@dataclass(frozen=True)
class LearnConfig:
    """Which recorded topics feed the arbiter, and what the supervisor ran.

    Attributes:
        state_topic: the state topic (the node's ``state`` after remapping, e.g. ``odom``;
            None: the one the recorded config names, else ``state``); a name finds ``/name``
            or a unique ``.../name``.
        nominal_topic: the command the robot executed (``nominal_cmd``, ``cmd_vel``, ...;
            None: as recorded, else ``nominal_cmd``).
        node_name: the params file section to read (``/**`` always applies), and the
            recorded supervisor to use when the log holds several.
        as_deployed: keep ``enabled`` from the parameters (default: supervision off).
        overrides: ``-p NAME:=VALUE`` items applied last.
        allow_damaged: learn from what is readable of a damaged log (else refused).
        params_files: more params files, after the one given to :func:`learn_log`.

    """

    state_topic: str | None = None
    nominal_topic: str | None = None
    node_name: str = 'supervisor'
    as_deployed: bool = False
    overrides: tuple[str, ...] = ()
    allow_damaged: bool = False
    params_files: tuple[str, ...] = ()

    def sources(self, params_file: str | os.PathLike[str] | None, model: SafetyModel) -> Any:
        """The :class:`~selfstab_ros.offline.setup.Sources` of these options."""
        from selfstab_ros.offline.setup import Sources
        topics = {role: name for role, name in (('state', self.state_topic),
                                                ('nominal', self.nominal_topic)) if name}
        files = ((str(params_file),) if params_file else ()) + tuple(self.params_files)
        return Sources(files, tuple(self.overrides), self.node_name, model, topics)


@dataclass
class LearnReport:
    """What learning from one or more logs did; ``merge`` adds reports up (Dask's reduce).

    Attributes:
        logs: the logs read.
        states, nominals: messages of each topic read.
        steps: control steps (fresh states consumed).
        learned: transitions learned into Omega and Psi.
        stale_gaps: times the input went stale or missing (each starts the pairing afresh).
        non_action: control steps whose command was no single configured action (an idle or
            unknown twist, a stop command that is no action, commands that changed within
            the step): their transition is not learned.
        rejected: messages the arbiter rejected (malformed, wrong frame, out-of-order stamp).
        invalid: transitions refused by the model (e.g. a non-finite change).
        reasons: rejection reason -> count (the first words of each).
        warnings: log problems (damage, missing topics).
        parameters_from: where each log's parameters came from, in words.

    """

    logs: list[str] = field(default_factory=list)
    states: int = 0
    nominals: int = 0
    steps: int = 0
    learned: int = 0
    stale_gaps: int = 0
    non_action: int = 0
    rejected: int = 0
    invalid: int = 0
    reasons: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    parameters_from: list[str] = field(default_factory=list)

    def merge(self, other: LearnReport) -> LearnReport:
        """Return the sum of two reports."""
        reasons = dict(self.reasons)
        for k, v in other.reasons.items():
            reasons[k] = reasons.get(k, 0) + v
        return LearnReport(
            self.logs + other.logs, self.states + other.states,
            self.nominals + other.nominals, self.steps + other.steps,
            self.learned + other.learned, self.stale_gaps + other.stale_gaps,
            self.non_action + other.non_action, self.rejected + other.rejected,
            self.invalid + other.invalid, reasons, self.warnings + other.warnings,
            self.parameters_from + other.parameters_from)

    def to_text(self) -> str:
        """Return a human-readable summary."""
        lines = [f'learned {self.learned} transitions from {len(self.logs)} log(s): '
                 f'{self.states} states, {self.nominals} commands, {self.steps} control steps',
                 f'  skipped: {self.stale_gaps} stale gaps (input older than its timeout, '
                 f'pairing restarted), {self.non_action} steps whose command was no single '
                 f'action, {self.rejected} rejected messages, {self.invalid} invalid transitions']
        for reason, n in sorted(self.reasons.items(), key=lambda kv: -kv[1])[:5]:
            lines.append(f'    rejected {n}x: {reason}')
        for log, where in zip(self.logs, self.parameters_from):
            lines.append(f'  parameters of {log}: {where}')
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def open_log(path: str | os.PathLike[str]) -> Any:
    """Open a log for reading (a ``.mcap``, a split set or a rosbag2 bag folder)."""
    from selfstab_ros.recording.bag import open_log as open_any
    return open_any(path)


def learn_log(path: str | os.PathLike[str], model: SafetyModel, config: LearnConfig,
              params_file: str | os.PathLike[str] | None = None,
              progress: Callable[[int], None] | None = None) -> LearnReport:
    """Learn one log into ``model`` through a fresh arbiter; return the report.

    The parameters are ``params_file``'s, else the supervisor config recorded in the log,
    then ``config.overrides``. The pairing restarts at the start of each log (no transition
    spans two logs).

    Raises:
        ConfigError: a topic is missing or cannot be decoded, bad parameters; DamagedLogError:
            a damaged log and not ``allow_damaged``; RecordingError: an unreadable log.

    """
    from selfstab_ros.offline.feed import ArbiterFeed, arrivals, log_problems, open_log_checked
    from selfstab_ros.offline.setup import resolve_setup

    log = open_log_checked(path, config.allow_damaged)
    setup = resolve_setup(log, config.sources(params_file, model))
    if 'nominal' not in setup.topics:
        raise ConfigError(f'{path}: no nominal topic '
                          f'{config.nominal_topic or "nominal_cmd"!r} (recorded: '
                          f'{", ".join(sorted(log.topics)) or "none"}); set --nominal-topic')
    supervision = setup.supervision
    check_quantization(model, supervision.params, str(params_file or path))
    p = supervision.params
    arbiter = supervision.new_arbiter()
    arbiter.set_enabled(p.enabled if config.as_deployed else False)
    arbiter.set_learning(True)
    feed = ArbiterFeed(arbiter, supervision.input_reader())
    report = LearnReport(logs=[str(path)], parameters_from=[setup.parameters_from])
    report.warnings += [f'{path}: {w}' for w in (*setup.warnings, *log_problems(log))]
    prev_stop = ''
    seen_step = False

    def account(command: Any, learned: int, invalid: int) -> None:
        """Tally one published command: a control step learned or skipped, or a gap."""
        nonlocal prev_stop, seen_step
        if command is None:
            return
        if command.step:
            report.steps += 1
            if seen_step:
                if arbiter.learned > learned:
                    report.learned += 1
                elif arbiter.not_learned > invalid:
                    report.invalid += 1
                else:
                    report.non_action += 1
            seen_step = True
        if command.kind.value == 'stop' and command.stop_kind in _INPUT_STOPS:
            if command.stop_kind in _GAP_STOPS and command.stop_kind != prev_stop and seen_step:
                report.stale_gaps += 1
            seen_step = False  # the arbiter forgot the step: the next one starts afresh
        prev_stop = command.stop_kind if command.kind.value == 'stop' else ''

    roles = {setup.topics['state']: 'state', setup.topics['nominal']: 'nominal'}
    for a in arrivals(log, roles, tick_hz=p.rate_hz):
        learned, invalid, rejected = arbiter.learned, arbiter.not_learned, arbiter.rejected
        if a.role == 'tick':
            command = feed.tick(a.time)
        else:
            if progress is not None:
                progress(1)
            if a.role == 'state':
                report.states += 1
                command = feed.state(a.time, a.message)[0]
            else:
                report.nominals += 1
                command = feed.nominal(a.time, a.message)[0]
        if arbiter.rejected > rejected:
            key = arbiter.last_rejection.split(':')[0] + ': ' + ' '.join(
                arbiter.last_rejection.split(':', 1)[-1].split()[:6])
            report.reasons[key] = report.reasons.get(key, 0) + 1
        account(command, learned, invalid)
    report.rejected = arbiter.rejected
    report.warnings += [f'{path}: {w}' for w in feed.warnings]
    arbiter.flush_refresh()
    return report


def supervision_for(params_file: str | os.PathLike[str], model: SafetyModel,
                    node_name: str = 'supervisor') -> Any:
    """Build the node's supervision from its params file over ``model`` (checked as rcl would).

    Raises:
        ConfigError: the params file is malformed or does not fit the model.

    """
    from selfstab_ros.supervisor.prepare import from_params_file

    supervision = from_params_file(params_file, model, node_name=node_name)
    check_quantization(model, supervision.params, str(params_file))
    return supervision


def check_quantization(model: SafetyModel, params: Any, source: str) -> None:
    """Refuse a params file whose quantization differs from the one the model's spec names.

    Raises:
        ConfigError: naming both, when the spec has ``quantization`` and the params disagree.

    """
    spec = model.spec if isinstance(getattr(model, 'spec', None), dict) else {}
    wanted = spec.get('quantization') if spec else None
    if not wanted:
        return
    dim = model.dim

    def full(values: Any, default: float) -> list[float]:
        vals = [float(v) for v in (values if isinstance(values, (list, tuple)) else [values])]
        vals = vals or [default]
        return vals * dim if len(vals) == 1 else vals

    size = full(wanted.get('cell_size', []), 0.0)
    origin = full(wanted.get('origin', 0.0), 0.0)
    have_size = full(list(params.state_cell_size), 0.0) if params.state_cell_size else []
    have_origin = full(list(params.state_origin), 0.0)
    if have_size != size or have_origin != origin:
        raise ConfigError(
            f'{source}: state_cell_size {list(params.state_cell_size)} / state_origin '
            f"{list(params.state_origin)} differ from the model spec's quantization "
            f'(cell_size {size}, origin {origin}): the supervisor would see other states')


def learn_logs(logs: Sequence[str | os.PathLike[str]],
               params_file: str | os.PathLike[str] | None, model: SafetyModel,
               config: LearnConfig | None = None,
               progress: Callable[[int], None] | None = None) -> tuple[SafetyModel, LearnReport]:
    """Learn every log, in order, onto ``model``; return the learned model and the report.

    ``params_file`` None: each log's recorded supervisor config. Each log is learned into an
    empty copy of ``model`` and the copies merge onto it in log order: the same arithmetic as
    the Dask fan-out, so both give identical models. With ``as_deployed`` the decisions depend
    on what was learned so far, so the logs are learned one after the other into ``model``.
    """
    cfg = config or LearnConfig()
    report = LearnReport()
    if cfg.as_deployed:
        for path in logs:
            report = report.merge(learn_log(path, model, cfg, params_file, progress))
        return model, report
    partials = []
    for path in logs:
        partial = empty_like(model)
        report = report.merge(learn_log(path, partial, cfg, params_file, progress))
        partials.append(partial)
    return merge_models([model, *partials]), report


def empty_like(model: SafetyModel) -> SafetyModel:
    """Return a model of the same spec with an empty Omega, Psi and transition store.

    Psi's bounds (de-duplication, cell size, capacity, seed), the store's capacity and seed,
    the spec and the metadata are kept, so merging it with partial models bounds them alike.
    """
    from selfstab_ros.core.transitions import TransitionStore
    out = SafetyModel(model.actions, model.legitimate, model.safe, model.metric,
                      Omega(model.actions, model.changes), model.visited.empty_like(),
                      model.state_names, dict(model.metadata),
                      transitions=TransitionStore(model.dim, len(model.actions),
                                                  capacity=model.transitions.capacity,
                                                  seed=model.transitions.seed),
                      spec=model.spec)
    return out


def merge_models(models: Sequence[SafetyModel]) -> SafetyModel:
    """Return a new model holding all of them, merged in order (:meth:`SafetyModel.merge`).

    Learning log A then log B (the pairing restarting at each log) gives the same model as
    learning A and B apart and merging the two in that order, while no capacity is reached;
    the inputs are left unchanged.

    Raises:
        ConfigError: for no model, or models of different specs (actions, regions, Sigma).

    """
    if not models:
        raise ConfigError('nothing to merge: no model given')
    merged = empty_like(models[0])
    for i, other in enumerate(models, start=1):
        try:
            merged.merge(other)
        except ConfigError as exc:
            raise ConfigError(f'cannot merge model {i} into model 1: {exc}') from None
    return merged
